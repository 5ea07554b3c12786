//! The errors of an evaluation: a run's (its saved config and policy, the simulator, writing
//! the report) as [`RunError`]s, and the evaluation's own: a bad setting, a figure or page
//! that failed to draw. gps-cli wraps them unchanged (its `CliError::Eval`) and maps each to
//! an exit code.

use std::path::PathBuf;
use thiserror::Error;

use gps_policy::PolicyError;
use gps_run::error::Cause;
use gps_run::RunError;

#[derive(Debug, Error)]
pub enum EvalError {
    /// A file or folder, the run's config or policy, the simulator or the numerics, as
    /// gps-run words it.
    #[error(transparent)]
    Run(#[from] RunError),
    /// An evaluation setting the user gave is wrong (`--samples`, `--placements`,
    /// `--offsets`, `--method`, `--sequence`); the message names the flag.
    #[error("{0}")]
    Usage(String),
    /// Drawing a figure or a trace page failed.
    #[error("{0}")]
    Failed(String),
}

impl EvalError {
    /// An error about the file or folder at `path` ([`RunError::file`]).
    pub fn file(path: impl Into<PathBuf>, cause: impl Into<Cause>) -> Self {
        EvalError::Run(RunError::file(path, cause))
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

impl From<PolicyError> for EvalError {
    fn from(error: PolicyError) -> Self {
        EvalError::Run(RunError::Policy(error))
    }
}
