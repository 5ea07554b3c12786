//! The errors of a reproduce: a training run's and an evaluation's as gps-run's [`RunError`]
//! and gps-eval's [`EvalError`], kept as they are, and the pipeline's own. gps-cli wraps them
//! unchanged (its `CliError::Reproduce`) and maps each to an exit code.

use std::path::PathBuf;
use thiserror::Error;

use gps_eval::EvalError;
use gps_run::error::Cause;
use gps_run::RunError;

#[derive(Debug, Error)]
pub enum ReproduceError {
    /// A training run's error (config, run folder, checkpoint, log, figures), as it is.
    #[error(transparent)]
    Run(#[from] RunError),
    /// An evaluation's error (its settings, the run it reads, its figures), as it is.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// A reproduce config is wrong: a sweep file's key, or an overlay (a method's variant, a
    /// local bound's) that cannot be written as TOML.
    #[error("{file}: {message}")]
    Config { file: String, message: String },
    /// A setting is wrong; the message names the flag.
    #[error("{0}")]
    Usage(String),
    /// A step failed that is none of the above: starting or waiting for a worker process,
    /// writing reproduce's JSON or figures.
    #[error("{0}")]
    Failed(String),
}

impl ReproduceError {
    /// An error about the file or folder at `path` ([`RunError::file`]): `cause` is the
    /// error met there (I/O, JSON, TOML) or a message saying what was wrong and what was
    /// expected.
    pub fn file(path: impl Into<PathBuf>, cause: impl Into<Cause>) -> Self {
        ReproduceError::Run(RunError::file(path, cause))
    }
}
