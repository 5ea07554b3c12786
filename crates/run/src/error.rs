//! The errors of a training run: each names the file or key and what was expected, and keeps
//! the error it comes from (I/O, JSON, TOML, the simulator, libtorch, the numerics) as its
//! source. gps-cli wraps them unchanged (its `CliError::Run`) and maps each to an exit code.

use std::path::PathBuf;
use thiserror::Error;

use gps_policy::PolicyError;

/// A boxed cause: an I/O, JSON or TOML error, or a message of our own.
pub type Cause = Box<dyn std::error::Error + Send + Sync>;

/// What went wrong (`what`, a message of ours) because of `source`, the error met there. The
/// message reads as one line, and `source` stays reachable through
/// [`std::error::Error::source`] for a caller that tells causes apart (an I/O error from a
/// corrupted file).
#[derive(Debug)]
pub struct Because {
    pub what: String,
    pub source: Cause,
    /// The cause in parentheses after `what` ("not valid JSON (…)") rather than after a colon.
    pub aside: bool,
}

impl Because {
    /// `what: source`.
    pub fn new(what: impl Into<String>, source: impl Into<Cause>) -> Self {
        Because {
            what: what.into(),
            source: source.into(),
            aside: false,
        }
    }

    /// `what (source)`.
    pub fn aside(what: impl Into<String>, source: impl Into<Cause>) -> Self {
        Because {
            aside: true,
            ..Because::new(what, source)
        }
    }
}

impl std::fmt::Display for Because {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.aside {
            write!(f, "{} ({})", self.what, self.source)
        } else {
            write!(f, "{}: {}", self.what, self.source)
        }
    }
}

impl std::error::Error for Because {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&*self.source)
    }
}

#[derive(Debug, Error)]
pub enum RunError {
    /// A config key (of a preset, the user's TOML, the command line or a saved run) is wrong.
    #[error("{file}: {message}")]
    Config { file: String, message: String },
    /// A config's text (a preset, the user's TOML, an overlay) is not TOML: `source` is
    /// TOML's error, which names the line and column (boxed as a [`Cause`], so that it is
    /// itself the source and the error stays small).
    #[error("{file}: {source}")]
    ConfigSyntax {
        file: String,
        #[source]
        source: Cause,
    },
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

    /// An error about the file or folder at `path` that says `what` went wrong because of
    /// `cause` (kept as the source): "PATH: what: cause".
    pub fn file_because(
        path: impl Into<PathBuf>,
        what: impl Into<String>,
        cause: impl Into<Cause>,
    ) -> Self {
        RunError::file(path, Because::new(what, cause))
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

/// The first error of type `T` in the `source()` chain of `error` (the error itself excluded).
#[cfg(test)]
pub(crate) fn cause_of<T: std::error::Error + 'static>(
    error: &dyn std::error::Error,
) -> Option<&T> {
    std::iter::successors(error.source(), |e| e.source()).find_map(|e| e.downcast_ref::<T>())
}
