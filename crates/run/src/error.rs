//! The errors of a training run: each names the file or key and what was expected, and keeps
//! the error it comes from (I/O, JSON, TOML, the simulator, libtorch, the numerics) as its
//! source. gps-cli wraps them unchanged (its `CliError::Run`) and maps each to an exit code.

use std::path::PathBuf;
use thiserror::Error;

use gps_policy::PolicyError;

/// A boxed cause: an I/O, JSON or TOML error, or a message of our own.
pub type Cause = Box<dyn std::error::Error + Send + Sync>;

#[derive(Debug, Error)]
pub enum RunError {
    /// A config key (of a preset, the user's TOML, the command line or a saved run) is wrong.
    #[error("{file}: {message}")]
    Config { file: String, message: String },
    /// The file or folder at `path` cannot be read or written, or holds the wrong thing.
    #[error("{}: {source}", path.display())]
    File {
        path: PathBuf,
        #[source]
        source: Cause,
    },
    /// A demonstration file cannot be read (mocap's error names the file and field).
    #[error("{0}")]
    Demo(#[from] mocap::ImportError),
    #[error("{context}: {source}")]
    Numerics {
        context: String,
        #[source]
        source: lfd_core::LfdError,
    },
    #[error("simulator: {context}{}{source}", if context.is_empty() { "" } else { ": " })]
    Simulator {
        context: String,
        #[source]
        source: hand_sim::SimError,
    },
    #[error("policy network: {0}")]
    Policy(#[from] PolicyError),
    /// Writing a policy, summary or report as JSON failed.
    #[error("writing {what} as JSON: {source}")]
    Json {
        what: &'static str,
        #[source]
        source: serde_json::Error,
    },
    /// Drawing a figure failed (plotters' errors are text).
    #[error("{0}")]
    Figure(String),
}

impl RunError {
    /// An error about the file or folder at `path`: `cause` is the error met there (I/O,
    /// JSON, TOML) or a message saying what was wrong and what was expected.
    pub fn file(path: impl Into<PathBuf>, cause: impl Into<Cause>) -> Self {
        RunError::File {
            path: path.into(),
            source: cause.into(),
        }
    }

    /// For `map_err`: a JSON serialisation error while writing `what`.
    pub fn json(what: &'static str) -> impl FnOnce(serde_json::Error) -> Self {
        move |source| RunError::Json { what, source }
    }

    /// A simulator error without further context.
    pub fn simulator(source: hand_sim::SimError) -> Self {
        RunError::Simulator {
            context: String::new(),
            source,
        }
    }
}

impl From<gps::GpsError<hand_sim::SimError, PolicyError>> for RunError {
    fn from(error: gps::GpsError<hand_sim::SimError, PolicyError>) -> Self {
        match error {
            gps::GpsError::Environment { context, source } => {
                RunError::Simulator { context, source }
            }
            gps::GpsError::Numerics { context, source } => RunError::Numerics { context, source },
            gps::GpsError::Learner(source) => RunError::Policy(source),
        }
    }
}
