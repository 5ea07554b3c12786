//! The errors of a reproduce: a training run's and an evaluation's as gps-run's [`RunError`]
//! and gps-eval's [`EvalError`], kept as they are, and the pipeline's own: a bad setting, a
//! sweep file or overlay, a file or folder of the output folder, a worker process, Slurm.
//! Each keeps the error it comes from as its source, and one about the user's input names the
//! file, the key or flag and what was expected. gps-cli wraps them unchanged (its
//! `CliError::Reproduce`) and maps each to an exit code.

use std::path::PathBuf;
use thiserror::Error;

use gps_eval::EvalError;
use gps_run::error::Cause;
use gps_run::RunError;

#[derive(Debug, Error)]
pub enum ReproduceError {
    /// A training run's error (config, run folder, checkpoint, log, figures, writing JSON), as
    /// it is.
    #[error(transparent)]
    Run(#[from] RunError),
    /// An evaluation's error (its settings, the run it reads, its figures), as it is.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// A setting is wrong: a flag of `gps-cli reproduce` (the message names it), a job index,
    /// a task without what the study needs, a run that reports another method.
    #[error("{0}")]
    Usage(String),
    /// `--tasks` names a task that does not exist.
    #[error("--tasks: {source}")]
    Tasks {
        #[source]
        source: hand_sim::SimError,
    },
    /// A sweep file is wrong: `message` names the key and what was expected.
    #[error("{}: {message}", file.display())]
    Sweep { file: PathBuf, message: String },
    /// A key of a sweep file does not read as what it should be (an unknown key, a wrong type).
    #[error("{}: key `{key}`: {source}", file.display())]
    SweepKey {
        file: PathBuf,
        key: String,
        #[source]
        source: Box<toml::de::Error>,
    },
    /// A grid point's config overlay does not load over its task's preset; the message is the
    /// config's own (which names the key), without the temporary file it was checked in.
    #[error(
        "{}: grid point {point} (`[config]`, `iterations` or `[grid]`): {}",
        file.display(),
        config_message(source)
    )]
    GridPoint {
        file: PathBuf,
        point: String,
        #[source]
        source: Box<RunError>,
    },
    /// A config overlay (a method's variant with the quick settings, a local bound's, a grid
    /// point's) cannot be written as TOML; `file` names where it comes from.
    #[error("{file}: {source}")]
    Overlay {
        file: String,
        #[source]
        source: toml::ser::Error,
    },
    /// The file or folder at `path` cannot be read, created, removed or made absolute, or the
    /// program there cannot be started: `what` says which.
    #[error("{}: {what}: {source}", path.display())]
    Io {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// A file of the output folder does not hold what reproduce writes there (`expected`: a
    /// reproduce plan, a job outcome, a list of Slurm submissions).
    #[error("{}: not {expected}: {source}", path.display())]
    Corrupt {
        path: PathBuf,
        expected: &'static str,
        #[source]
        source: serde_json::Error,
    },
    /// A local pool's worker process cannot be found or waited for: `what` says which.
    #[error("{what}: {source}")]
    Worker {
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// Slurm's `sbatch` or `squeue` cannot be run; `needs` says what for and where to look.
    #[error("cannot run {program} ({source}): {needs}")]
    SlurmCommand {
        program: &'static str,
        needs: String,
        #[source]
        source: std::io::Error,
    },
    /// `sbatch` or `squeue` ran and failed, or answered what reproduce cannot read; the
    /// message has the command, its status and what it said.
    #[error("{0}")]
    Slurm(String),
    /// The binary the Slurm array tasks are to run cannot be found.
    #[error("cannot find the gps-cli binary: {source}")]
    SlurmBinary {
        #[source]
        source: std::io::Error,
    },
    /// A reproduce ended with failed jobs; the message names them and their logs, and says
    /// where the report (written all the same) is and how to retry them.
    #[error("{0}")]
    JobsFailed(String),
    /// A figure has nothing to draw.
    #[error("no {what} to plot")]
    NothingToPlot { what: &'static str },
}

/// A config error's own message (which names the key, or TOML's line and column), else the
/// whole error.
fn config_message(error: &RunError) -> String {
    match error {
        RunError::Config { message, .. } => message.clone(),
        RunError::ConfigSyntax { source, .. } => source.to_string(),
        other => other.to_string(),
    }
}

impl ReproduceError {
    /// An error about the file or folder at `path` ([`RunError::file`]): `cause` is the
    /// error met there (I/O, JSON, TOML) or a message saying what was wrong and what was
    /// expected.
    pub fn file(path: impl Into<PathBuf>, cause: impl Into<Cause>) -> Self {
        ReproduceError::Run(RunError::file(path, cause))
    }

    /// For `map_err`: an I/O error at `path` during `what` ([`ReproduceError::Io`]).
    pub fn io(path: impl Into<PathBuf>, what: &'static str) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.into();
        move |source| ReproduceError::Io { path, what, source }
    }

    /// For `map_err`: the file at `path` does not read as `expected` ([`ReproduceError::Corrupt`]).
    pub fn corrupt(
        path: impl Into<PathBuf>,
        expected: &'static str,
    ) -> impl FnOnce(serde_json::Error) -> Self {
        let path = path.into();
        move |source| ReproduceError::Corrupt {
            path,
            expected,
            source,
        }
    }
}
