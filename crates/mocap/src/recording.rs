//! [`Recording`]: marker samples as read from any supported file, before any processing.

use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::ImportError;
use crate::units::LengthUnit;

/// The file layout a recording was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceFormat {
    C3d,
    MotiveCsv,
    PlainCsv,
    /// Generated in a simulator scene (the shipped demonstrations).
    Synthetic,
}

impl fmt::Display for SourceFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SourceFormat::C3d => "C3D",
            SourceFormat::MotiveCsv => "OptiTrack Motive CSV",
            SourceFormat::PlainCsv => "plain CSV",
            SourceFormat::Synthetic => "simulated capture",
        })
    }
}

/// Marker samples in the recording's own units and frame.
///
/// Invariants (checked by [`Recording::new`]): every frame has one sample slot per label,
/// times are finite and strictly increasing, the rate is finite and positive, and every present
/// sample is finite (a missing sample is `None`).
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    format: SourceFormat,
    labels: Vec<String>,
    rate_hz: f64,
    first_frame: u64,
    times: Vec<f64>,
    samples: Vec<Vec<Option<[f64; 3]>>>,
    units_label: String,
    /// What the reader noticed but read past, e.g. frame counts that disagree.
    warnings: Vec<String>,
}

impl Recording {
    /// A recording from its parts; `samples[f][m]` is marker m at frame f (`None` = missing),
    /// `times[f]` seconds from the first frame, `units_label` the unit as the file states it
    /// (empty if it states none).
    pub fn new(
        format: SourceFormat,
        labels: Vec<String>,
        rate_hz: f64,
        first_frame: u64,
        times: Vec<f64>,
        samples: Vec<Vec<Option<[f64; 3]>>>,
        units_label: String,
    ) -> Result<Recording, String> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(format!("frame rate {rate_hz} is not a positive number"));
        }
        if times.len() != samples.len() {
            return Err(format!(
                "{} time stamps for {} frames",
                times.len(),
                samples.len()
            ));
        }
        for (f, row) in samples.iter().enumerate() {
            if row.len() != labels.len() {
                return Err(format!(
                    "frame {f} has {} markers, expected {}",
                    row.len(),
                    labels.len()
                ));
            }
            if row
                .iter()
                .flatten()
                .any(|p| p.iter().any(|v| !v.is_finite()))
            {
                return Err(format!("frame {f} has a non-finite sample"));
            }
        }
        if times.iter().any(|t| !t.is_finite()) {
            return Err("a time stamp is not finite".into());
        }
        for (f, w) in times.windows(2).enumerate() {
            if w[1] <= w[0] {
                return Err(format!(
                    "time stamps are not strictly increasing at frame {}: {} then {}",
                    f + 1,
                    w[0],
                    w[1]
                ));
            }
        }
        Ok(Recording {
            format,
            labels,
            rate_hz,
            first_frame,
            times,
            samples,
            units_label,
            warnings: Vec::new(),
        })
    }

    /// The recording with the reader's `warnings` attached.
    pub fn with_warnings(mut self, warnings: Vec<String>) -> Recording {
        self.warnings = warnings;
        self
    }

    /// What the reader noticed but read past (for example a header whose frame range
    /// disagrees with `POINT:FRAMES`), one sentence each.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    pub fn format(&self) -> SourceFormat {
        self.format
    }

    /// Marker labels as the file names them (subject prefixes such as `Derrick:` kept).
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// Labels with any subject prefix removed: the text after the last `:`.
    pub fn labels_without_prefix(&self) -> Vec<String> {
        self.labels
            .iter()
            .map(|l| strip_subject_prefix(l).to_string())
            .collect()
    }

    /// Frames per second as the file states it.
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// The number of the first frame as the file counts it.
    pub fn first_frame(&self) -> u64 {
        self.first_frame
    }

    pub fn frame_count(&self) -> usize {
        self.samples.len()
    }

    /// Seconds from the first frame, one per frame.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// Marker `marker` at frame index `frame` (0-based), `None` if missing or out of range.
    pub fn sample(&self, frame: usize, marker: usize) -> Option<[f64; 3]> {
        self.samples.get(frame)?.get(marker).copied().flatten()
    }

    /// All samples, `[frame][marker]`.
    pub fn samples(&self) -> &[Vec<Option<[f64; 3]>>] {
        &self.samples
    }

    /// The units as the file states them, empty if it states none.
    pub fn units_label(&self) -> &str {
        &self.units_label
    }

    /// The units parsed from [`Recording::units_label`], `None` if absent or unknown.
    pub fn units(&self) -> Option<LengthUnit> {
        LengthUnit::parse(&self.units_label)
    }

    /// Missing samples of each marker.
    pub fn missing_per_marker(&self) -> Vec<usize> {
        let mut counts = vec![0; self.labels.len()];
        for row in &self.samples {
            for (c, s) in counts.iter_mut().zip(row) {
                if s.is_none() {
                    *c += 1;
                }
            }
        }
        counts
    }
}

/// The label without a subject prefix: the text after the last `:`.
pub fn strip_subject_prefix(label: &str) -> &str {
    label.rsplit(':').next().unwrap_or(label)
}

/// Reads a recording, choosing the reader by extension (`.c3d`; `.csv`, `.txt`) or, for any
/// other extension, by content: a C3D header key (byte 2 = 0x50) with a valid processor byte,
/// else UTF-8 text is read as CSV. Motive CSV is told from plain CSV by its first row starting
/// with `Format Version`.
pub fn read_recording(path: &Path) -> Result<Recording, ImportError> {
    let bytes = std::fs::read(path).map_err(|source| ImportError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .unwrap_or_default();
    let as_c3d = |bytes: &[u8]| {
        crate::c3d::read_c3d(bytes).map_err(|source| ImportError::C3d {
            file: path.to_path_buf(),
            source,
        })
    };
    let as_csv = |bytes: &[u8]| {
        let text = std::str::from_utf8(bytes).map_err(|e| ImportError::NotMotionCapture {
            file: path.to_path_buf(),
            reason: format!(
                "expected a UTF-8 text CSV, but byte {} is not valid UTF-8",
                e.valid_up_to()
            ),
        })?;
        crate::csv::read_csv(text).map_err(|source| ImportError::Csv {
            file: path.to_path_buf(),
            source,
        })
    };
    match ext.as_str() {
        "c3d" => as_c3d(&bytes),
        "csv" | "txt" => as_csv(&bytes),
        _ if crate::c3d::looks_like_c3d(&bytes) => as_c3d(&bytes),
        _ if std::str::from_utf8(&bytes).is_ok() => as_csv(&bytes),
        _ => Err(ImportError::NotMotionCapture {
            file: path.to_path_buf(),
            reason: "neither a C3D file (no C3D header key and processor byte) nor a UTF-8 \
                     text CSV"
                .into(),
        }),
    }
}
