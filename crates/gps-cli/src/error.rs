//! The errors gps-cli reports to its user: each names the file or key and what was expected.

use std::path::PathBuf;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum CliError {
    #[error("{file}: {message}")]
    Config { file: String, message: String },
    #[error("{}: {message}", path.display())]
    File { path: PathBuf, message: String },
    #[error("{0}")]
    Usage(String),
    #[error("{context}: {source}")]
    Numerics {
        context: String,
        source: lfd_core::LfdError,
    },
    #[error("{0}")]
    Import(#[from] mocap::ImportError),
    #[error("simulator: {0}")]
    Simulator(String),
    #[error("policy network: {0}")]
    Policy(String),
}

impl CliError {
    pub fn file(path: impl Into<PathBuf>, message: impl ToString) -> Self {
        CliError::File {
            path: path.into(),
            message: message.to_string(),
        }
    }
}
