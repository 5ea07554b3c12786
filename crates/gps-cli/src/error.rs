//! The errors gps-cli reports to its user: each names the file or key and what was expected,
//! and keeps the error it comes from (I/O, JSON, the simulator, libtorch, the numerics) as its
//! source.

use std::path::PathBuf;
use thiserror::Error;

use crate::policy::PolicyError;

/// A boxed cause: an I/O, JSON or TOML error, or a message of our own.
pub type Cause = Box<dyn std::error::Error + Send + Sync>;

#[derive(Debug, Error)]
pub enum CliError {
    #[error("{file}: {message}")]
    Config { file: String, message: String },
    #[error("{}: {source}", path.display())]
    File {
        path: PathBuf,
        #[source]
        source: Cause,
    },
    #[error("{0}")]
    Usage(String),
    #[error("{context}: {source}")]
    Numerics {
        context: String,
        #[source]
        source: lfd_core::LfdError,
    },
    #[error("{0}")]
    Import(#[from] mocap::ImportError),
    #[error("simulator: {context}{}{source}", if context.is_empty() { "" } else { ": " })]
    Simulator {
        context: String,
        #[source]
        source: hand_sim::SimError,
    },
    #[error("policy network: {0}")]
    Policy(#[from] PolicyError),
    /// Writing a report, summary or trace as JSON failed.
    #[error("writing {what} as JSON: {source}")]
    Json {
        what: &'static str,
        #[source]
        source: serde_json::Error,
    },
}

impl CliError {
    /// An error about the file or folder at `path`: `cause` is the error met there (I/O,
    /// JSON, TOML) or a message saying what was wrong and what was expected.
    pub fn file(path: impl Into<PathBuf>, cause: impl Into<Cause>) -> Self {
        CliError::File {
            path: path.into(),
            source: cause.into(),
        }
    }

    /// For `map_err`: a JSON serialisation error while writing `what`.
    pub fn json(what: &'static str) -> impl FnOnce(serde_json::Error) -> Self {
        move |source| CliError::Json { what, source }
    }

    /// A simulator error without further context.
    pub fn simulator(source: hand_sim::SimError) -> Self {
        CliError::Simulator {
            context: String::new(),
            source,
        }
    }
}

impl From<gps::GpsError<hand_sim::SimError, PolicyError>> for CliError {
    fn from(error: gps::GpsError<hand_sim::SimError, PolicyError>) -> Self {
        match error {
            gps::GpsError::Environment { context, source } => {
                CliError::Simulator { context, source }
            }
            gps::GpsError::Numerics { context, source } => CliError::Numerics { context, source },
            gps::GpsError::Learner(source) => CliError::Policy(source),
        }
    }
}
