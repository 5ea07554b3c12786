//! The errors of an evaluation: a run's (its saved config and policy, the simulator, writing
//! the report) as [`RunError`]s, and the evaluation's own: a bad setting, a folder or file it
//! cannot create or read, a figure or page that failed to draw. Each keeps the error it comes
//! from as its source. gps-cli wraps them unchanged (its `CliError::Eval`) and maps each to
//! an exit code.

use std::path::PathBuf;
use thiserror::Error;

use gps_run::error::Cause;
use gps_run::RunError;

#[derive(Debug, Error)]
pub enum EvalError {
    /// A file or folder, the run's config or policy, the simulator or the numerics, as
    /// gps-run words it.
    #[error(transparent)]
    Run(#[from] RunError),
    /// An evaluation setting the user gave is wrong (`--samples`, `--placements`,
    /// `--method`, `--sequence`); the message names the flag.
    #[error("{0}")]
    Usage(String),
    /// `--offsets` places the hand where the task's scene cannot be built (the abacus has no
    /// placement axis).
    #[error("--offsets: {source}")]
    Offsets {
        #[source]
        source: hand_sim::SimError,
    },
    /// The folder or file at `path` cannot be created or read: `what` says which step (the
    /// report folder, the run's `policy.json`).
    #[error("{}: {what}: {source}", path.display())]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// Drawing the figure `title` failed (plotters' error, or why there is nothing to draw).
    #[error("plotting `{title}`: {source}")]
    Figure {
        title: String,
        #[source]
        source: Cause,
    },
    /// A trace's HTML page could not embed the trace's data as JSON.
    #[error("trace page of {title}: {source}")]
    TracePage {
        title: String,
        #[source]
        source: serde_json::Error,
    },
}

impl EvalError {
    /// An error about the file or folder at `path` ([`RunError::file`]).
    pub fn file(path: impl Into<PathBuf>, cause: impl Into<Cause>) -> Self {
        EvalError::Run(RunError::file(path, cause))
    }

    /// An I/O error at `path` during `what` ([`EvalError::Io`]).
    pub fn io(path: impl Into<PathBuf>, what: &'static str, source: std::io::Error) -> Self {
        EvalError::Io {
            path: path.into(),
            what,
            source,
        }
    }

    /// For `map_err`: a JSON serialisation error while writing `what` ([`RunError::json`]).
    pub fn json(what: &'static str) -> impl FnOnce(serde_json::Error) -> Self {
        move |source| EvalError::Run(RunError::json(what)(source))
    }

    /// A simulator error without further context ([`RunError::simulator`]).
    pub fn simulator(source: hand_sim::SimError) -> Self {
        EvalError::Run(RunError::simulator(source))
    }
}
