//! The error of every public function of the crate. Each variant names the file.

use std::path::PathBuf;

use thiserror::Error;

use crate::c3d::C3dError;
use crate::csv::CsvError;

/// Why a recording could not be read or imported, or a demonstration file not read or written.
#[derive(Debug, Error)]
pub enum ImportError {
    #[error("{}: cannot read or write the file: {source}", file.display())]
    Io {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not a motion-capture recording: {reason}", file.display())]
    NotMotionCapture { file: PathBuf, reason: String },
    #[error("{}: invalid C3D file: {source}", file.display())]
    C3d { file: PathBuf, source: C3dError },
    #[error("{}: invalid CSV recording: {source}", file.display())]
    Csv { file: PathBuf, source: CsvError },
    #[error("{}: units: {reason}", file.display())]
    Units { file: PathBuf, reason: String },
    #[error("{}: invalid import configuration: {reason}", file.display())]
    Config { file: PathBuf, reason: String },
    #[error("{}: marker mapping: {reason}", file.display())]
    Mapping { file: PathBuf, reason: String },
    #[error(
        "{}: marker `{marker}` (label `{label}`) is missing for {frames} frames ({seconds:.3} s) \
         at frames {first_frame}..={last_frame}, longer than the gap limit of {limit_frames} frames",
        file.display()
    )]
    GapTooLong {
        file: PathBuf,
        marker: String,
        label: String,
        first_frame: u64,
        last_frame: u64,
        frames: usize,
        seconds: f64,
        limit_frames: usize,
    },
    #[error("{}: no usable samples: {reason}", file.display())]
    NoData { file: PathBuf, reason: String },
    #[error(
        "{}: no marker moved more than {threshold_m} m from its first or last position, \
         so there is no motion to trim to (lower the trim threshold or disable trimming)",
        file.display()
    )]
    NoMotion { file: PathBuf, threshold_m: f64 },
    #[error(
        "{}: recording too short for the task's horizon: {steps} steps at {rate_hz} Hz \
         ({duration_s:.3} s) after trimming, the horizon needs {horizon} steps ({needed_s:.3} s)",
        file.display()
    )]
    TooShort {
        file: PathBuf,
        steps: usize,
        rate_hz: f64,
        duration_s: f64,
        horizon: usize,
        needed_s: f64,
    },
    #[error("{}: does not fit the task's layout: {reason}", file.display())]
    Layout { file: PathBuf, reason: String },
    #[error("{}: line {line}, column {column}: {reason}", file.display())]
    Json {
        file: PathBuf,
        line: usize,
        column: usize,
        reason: String,
    },
    /// The demonstration does not validate or serialise: `source` is the error met (the
    /// numerics crate's check, serde_json's) or a message saying what is wrong.
    #[error("{}: invalid demonstration: {source}", file.display())]
    InvalidDemo {
        file: PathBuf,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
}

impl ImportError {
    /// The file the error is about.
    pub fn file(&self) -> &std::path::Path {
        match self {
            ImportError::Io { file, .. }
            | ImportError::NotMotionCapture { file, .. }
            | ImportError::C3d { file, .. }
            | ImportError::Csv { file, .. }
            | ImportError::Units { file, .. }
            | ImportError::Config { file, .. }
            | ImportError::Mapping { file, .. }
            | ImportError::GapTooLong { file, .. }
            | ImportError::NoData { file, .. }
            | ImportError::NoMotion { file, .. }
            | ImportError::TooShort { file, .. }
            | ImportError::Layout { file, .. }
            | ImportError::Json { file, .. }
            | ImportError::InvalidDemo { file, .. } => file,
        }
    }
}
