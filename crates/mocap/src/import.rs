//! From a recording to an object-centric demonstration ([`lfd_core::Demo`]).
//!
//! The steps, in order:
//! 1. **Mapping**: each task marker NAME takes the recording label LABEL of `NAME=LABEL`
//!    (without a mapping, the label equal to the task name). A label matches exactly, or, with
//!    `strip_subject_prefix`, after removing a subject prefix (`Derrick:RSHO` matches `RSHO`);
//!    two matches are an error. The mapping must name exactly the task's markers.
//! 2. **Units** to metres: the configured units, else the file's.
//! 3. **Common span**: from the first to the last frame in which every mapped marker is present
//!    (leading and trailing occlusions are cut, never extrapolated).
//! 4. **Trim** (optional): with threshold δ, the motion starts at the first frame where some
//!    marker is farther than δ from its position in the span's first frame, and ends at the last
//!    frame where some marker is farther than δ from its position in the span's last frame; the
//!    window is that range widened by `padding_s` on each side, clipped to the span, and then
//!    moved outward to the nearest frames where every mapped marker is present.
//! 5. **Gaps** inside the window: a run of at most `max_gap` missing frames is filled by linear
//!    interpolation in time between its neighbours; a longer run is an error naming the marker,
//!    frames and length.
//! 6. **Frame**: p_task = R p + t ([`FrameSpec`]; the centroid rule uses the window's first frame).
//! 7. **Resample** to `rate_hz` by linear interpolation at t_k = k / rate_hz from the window
//!    start, k = 0 .. floor(duration × rate_hz) (a source sample at t_k is taken as it is).
//! 8. **Horizon**: fewer than T steps is an error; more are cut to the first T.
//! 9. **Velocities** by central differences on the resampled positions
//!    ([`central_difference_velocities`]).
//! 10. **Tracking covariance** Σ: diagonal, σ_p² on positions and σ_v² on velocities
//!     ([`TrackingStd`]).

use std::fmt;
use std::path::{Path, PathBuf};

use lfd_core::demo::DEMO_FORMAT_VERSION;
use lfd_core::{Demo, Provenance};
use serde_json::json;

use crate::error::ImportError;
use crate::frame::{apply, FrameSpec};
use crate::recording::{read_recording, strip_subject_prefix, Recording, SourceFormat};
use crate::units::LengthUnit;

/// The most control steps an import produces (a guard against a mistyped rate).
pub const MAX_STEPS: usize = 1_000_000;

/// Trimming to the motion (module docs, step 4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrimConfig {
    /// δ, metres: a marker farther than this from its first (last) position is moving.
    pub threshold_m: f64,
    /// Kept before the motion starts and after it ends, seconds.
    pub padding_s: f64,
}

/// The longest gap filled by interpolation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GapLimit {
    /// In recording frames.
    Frames(usize),
    /// In seconds: floor(seconds × recording rate) frames.
    Seconds(f64),
}

impl GapLimit {
    fn frames(self, rate_hz: f64) -> usize {
        match self {
            GapLimit::Frames(n) => n,
            GapLimit::Seconds(s) => (s * rate_hz + 1e-9).floor().max(0.0) as usize,
        }
    }
}

/// Standard deviations of the diagonal tracking covariance Σ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingStd {
    /// σ_p, metres, on every position coordinate.
    pub position_m: f64,
    /// σ_v, metres per second, on every velocity coordinate; `None` is σ_p × rate_hz (a one-step
    /// position error of σ_p at the control rate).
    pub velocity_m_per_s: Option<f64>,
}

/// What to import and how (module docs for each step).
#[derive(Debug, Clone, PartialEq)]
pub struct ImportConfig {
    /// The task the demonstration is for (written into the demo).
    pub task: String,
    /// The demonstration's name; `None` is the file stem.
    pub demo_name: Option<String>,
    /// The task layout's marker names, in the layout's order.
    pub expected_markers: Vec<String>,
    /// T, the task's horizon in control steps; `None` keeps every step.
    pub horizon: Option<usize>,
    /// The control rate, Hz (default 5).
    pub rate_hz: f64,
    /// (task marker name, recording label) pairs; empty maps each task name to the same label.
    pub marker_map: Vec<(String, String)>,
    /// Let a label match after removing a subject prefix (default true).
    pub strip_subject_prefix: bool,
    /// Overrides the file's units (required when the file states none).
    pub units: Option<LengthUnit>,
    /// The task frame (default identity).
    pub frame: FrameSpec,
    /// The longest gap interpolated (default 0.2 s).
    pub max_gap: GapLimit,
    /// Trimming to the motion (default δ = 0.01 m, 0.5 s padding); `None` keeps the span.
    pub trim: Option<TrimConfig>,
    /// Σ's standard deviations (default σ_p = 0.01 m, σ_v = σ_p × rate_hz).
    pub tracking: TrackingStd,
}

impl ImportConfig {
    /// A configuration with the defaults listed on each field.
    pub fn new(task: impl Into<String>, expected_markers: Vec<String>) -> ImportConfig {
        ImportConfig {
            task: task.into(),
            demo_name: None,
            expected_markers,
            horizon: None,
            rate_hz: 5.0,
            marker_map: Vec::new(),
            strip_subject_prefix: true,
            units: None,
            frame: FrameSpec::Identity,
            max_gap: GapLimit::Seconds(0.2),
            trim: Some(TrimConfig {
                threshold_m: 0.01,
                padding_s: 0.5,
            }),
            tracking: TrackingStd {
                position_m: 0.01,
                velocity_m_per_s: None,
            },
        }
    }

    /// Parses the `--markers` form `NAME=LABEL,NAME=LABEL,...` (blanks around names ignored).
    pub fn parse_marker_map(text: &str) -> Result<Vec<(String, String)>, String> {
        text.split(',')
            .filter(|p| !p.trim().is_empty())
            .map(|pair| match pair.split_once('=') {
                Some((n, l)) if !n.trim().is_empty() && !l.trim().is_empty() => {
                    Ok((n.trim().to_string(), l.trim().to_string()))
                }
                _ => Err(format!(
                    "`{}` is not NAME=LABEL (task marker name = recording label)",
                    pair.trim()
                )),
            })
            .collect()
    }

    fn check(&self) -> Result<(), String> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.rate_hz) {
            return Err(format!("rate_hz {} is not a positive number", self.rate_hz));
        }
        if self.horizon == Some(0) {
            return Err("the horizon must be at least 1 step".into());
        }
        if self.expected_markers.is_empty() {
            return Err("the task names no markers".into());
        }
        for (i, n) in self.expected_markers.iter().enumerate() {
            if self.expected_markers[..i].contains(n) {
                return Err(format!("the task names marker `{n}` twice"));
            }
        }
        if let Some(t) = self.trim {
            if !(positive(t.threshold_m) && t.padding_s.is_finite() && t.padding_s >= 0.0) {
                return Err(format!(
                    "trim threshold {} m must be positive and padding {} s non-negative",
                    t.threshold_m, t.padding_s
                ));
            }
        }
        if let GapLimit::Seconds(s) = self.max_gap {
            if !(s.is_finite() && s >= 0.0) {
                return Err(format!("max gap {s} s is not a non-negative number"));
            }
        }
        if !positive(self.tracking.position_m)
            || self.tracking.velocity_m_per_s.is_some_and(|v| !positive(v))
        {
            return Err("tracking standard deviations must be positive numbers".into());
        }
        self.frame.check()
    }
}

/// A filled gap, in the recording's frame numbering.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilledGap {
    pub first_frame: u64,
    pub last_frame: u64,
}

/// Per task marker: where it came from and how it moved in the demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerSummary {
    pub name: String,
    pub label: String,
    pub gaps_filled: Vec<FilledGap>,
    /// max - min of each task-frame coordinate over the demonstration, metres.
    pub range_of_motion_m: [f64; 3],
    /// max_t |p_t - p_0|, metres.
    pub max_displacement_m: f64,
}

/// What an import did: for `--dry-run`.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportSummary {
    pub file: PathBuf,
    pub format: SourceFormat,
    /// Markers in the recording (all of them, mapped or not).
    pub recording_markers: usize,
    pub source_rate_hz: f64,
    pub source_frames: usize,
    pub source_units: LengthUnit,
    /// The imported window, recording frame numbers, inclusive.
    pub window_frames: (u64, u64),
    /// The window in seconds from the recording's first frame.
    pub window_s: (f64, f64),
    pub rate_hz: f64,
    pub steps: usize,
    /// Steps past the horizon that were cut.
    pub steps_dropped: usize,
    /// (steps - 1) / rate_hz.
    pub duration_s: f64,
    pub markers: Vec<MarkerSummary>,
    /// The reader's warnings about the recording ([`Recording::warnings`]).
    pub warnings: Vec<String>,
}

impl ImportSummary {
    pub fn gaps_filled(&self) -> usize {
        self.markers.iter().map(|m| m.gaps_filled.len()).sum()
    }
}

impl fmt::Display for ImportSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} ({}): {} markers, {} Hz, {} frames, units {}",
            self.file.display(),
            self.format,
            self.recording_markers,
            self.source_rate_hz,
            self.source_frames,
            self.source_units
        )?;
        writeln!(
            f,
            "window: frames {}..={} ({:.3} s to {:.3} s)",
            self.window_frames.0, self.window_frames.1, self.window_s.0, self.window_s.1
        )?;
        write!(
            f,
            "demonstration: {} steps at {} Hz, {:.3} s",
            self.steps, self.rate_hz, self.duration_s
        )?;
        if self.steps_dropped > 0 {
            write!(f, " ({} steps past the horizon cut)", self.steps_dropped)?;
        }
        writeln!(f)?;
        writeln!(f, "gaps filled: {}", self.gaps_filled())?;
        for m in &self.markers {
            let r = m.range_of_motion_m;
            write!(
                f,
                "  {} <- {}: range of motion x {:.4} m, y {:.4} m, z {:.4} m; max displacement {:.4} m",
                m.name, m.label, r[0], r[1], r[2], m.max_displacement_m
            )?;
            if !m.gaps_filled.is_empty() {
                let gaps: Vec<String> = m
                    .gaps_filled
                    .iter()
                    .map(|g| format!("{}..={}", g.first_frame, g.last_frame))
                    .collect();
                write!(f, "; gaps filled at frames {}", gaps.join(", "))?;
            }
            writeln!(f)?;
        }
        Ok(())
    }
}

/// What a recording holds: for `--list`.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingInfo {
    pub file: PathBuf,
    pub format: SourceFormat,
    pub labels: Vec<String>,
    pub rate_hz: f64,
    pub frame_count: usize,
    pub first_frame: u64,
    /// The units as the file states them ("" if it states none).
    pub units_label: String,
    pub units: Option<LengthUnit>,
    pub missing_per_marker: Vec<usize>,
    /// The reader's warnings about the recording ([`Recording::warnings`]).
    pub warnings: Vec<String>,
}

impl RecordingInfo {
    pub fn of(file: &Path, rec: &Recording) -> RecordingInfo {
        RecordingInfo {
            file: file.to_path_buf(),
            format: rec.format(),
            labels: rec.labels().to_vec(),
            rate_hz: rec.rate_hz(),
            frame_count: rec.frame_count(),
            first_frame: rec.first_frame(),
            units_label: rec.units_label().to_string(),
            units: rec.units(),
            missing_per_marker: rec.missing_per_marker(),
            warnings: rec.warnings().to_vec(),
        }
    }
}

impl fmt::Display for RecordingInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let units = match (self.units, self.units_label.is_empty()) {
            (Some(u), _) => u.to_string(),
            (None, true) => "not stated (give --units)".to_string(),
            (None, false) => format!("`{}` (not recognised, give --units)", self.units_label),
        };
        writeln!(
            f,
            "{} ({}): {} markers, {} Hz, {} frames from frame {}, units {}",
            self.file.display(),
            self.format,
            self.labels.len(),
            self.rate_hz,
            self.frame_count,
            self.first_frame,
            units
        )?;
        for (label, missing) in self.labels.iter().zip(&self.missing_per_marker) {
            writeln!(f, "  {label}: {missing} missing samples")?;
        }
        Ok(())
    }
}

/// Reads the recording at `path` and describes it.
pub fn list(path: &Path) -> Result<RecordingInfo, ImportError> {
    Ok(RecordingInfo::of(path, &read_recording(path)?))
}

/// Reads the recording at `path` and imports it (module docs).
pub fn import(path: &Path, config: &ImportConfig) -> Result<(Demo, ImportSummary), ImportError> {
    let rec = read_recording(path)?;
    import_recording(&rec, path, config)
}

/// v_t = (p_{t+1} - p_{t-1}) × rate / 2 inside, one-sided (p_1 - p_0) × rate and
/// (p_{T-1} - p_{T-2}) × rate at the ends, zero when T = 1. `positions[t][m]`.
pub fn central_difference_velocities(
    positions: &[Vec<[f64; 3]>],
    rate_hz: f64,
) -> Vec<Vec<[f64; 3]>> {
    let n = positions.len();
    (0..n)
        .map(|t| {
            let (a, b, scale) = match (t, n) {
                (_, 1) => (0, 0, 0.0),
                (0, _) => (0, 1, rate_hz),
                _ if t == n - 1 => (n - 2, n - 1, rate_hz),
                _ => (t - 1, t + 1, rate_hz / 2.0),
            };
            positions[a]
                .iter()
                .zip(&positions[b])
                .map(|(p, q)| {
                    [
                        (q[0] - p[0]) * scale,
                        (q[1] - p[1]) * scale,
                        (q[2] - p[2]) * scale,
                    ]
                })
                .collect()
        })
        .collect()
}

/// A task marker resolved to the recording: (task name, recording label, recording index).
type Resolved = (String, String, usize);

/// One marker's samples per recording frame, in metres; `None` where it is missing.
type Series = Vec<Option<[f64; 3]>>;

/// Resolves the mapping to (task name, label, recording index) in the task's order (step 1).
fn resolve_mapping(
    rec: &Recording,
    file: &Path,
    config: &ImportConfig,
) -> Result<Vec<Resolved>, ImportError> {
    let pairs = mapping_pairs(file, config)?;
    let labels = rec.labels();
    let mut out: Vec<Resolved> = Vec::new();
    for name in &config.expected_markers {
        let label = &pairs
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, l)| l.clone())
            .unwrap_or_default();
        let i = find_label(labels, name, label, config.strip_subject_prefix, file)?;
        if let Some((other, _, _)) = out.iter().find(|(_, _, j)| *j == i) {
            return Err(ImportError::Mapping {
                file: file.to_path_buf(),
                reason: format!(
                    "task markers `{other}` and `{name}` both map to label `{}`",
                    labels[i]
                ),
            });
        }
        out.push((name.clone(), labels[i].clone(), i));
    }
    Ok(out)
}

/// The (task name, label) pairs of the mapping, checked to name each of the task's markers
/// exactly once; without a mapping, each task name is its own label.
fn mapping_pairs(file: &Path, config: &ImportConfig) -> Result<Vec<(String, String)>, ImportError> {
    let layout_err = |reason: String| ImportError::Layout {
        file: file.to_path_buf(),
        reason,
    };
    let pairs: Vec<(String, String)> = if config.marker_map.is_empty() {
        config
            .expected_markers
            .iter()
            .map(|n| (n.clone(), n.clone()))
            .collect()
    } else {
        config.marker_map.clone()
    };
    let names: Vec<&String> = pairs.iter().map(|(n, _)| n).collect();
    for (i, n) in names.iter().enumerate() {
        if names[..i].contains(n) {
            return Err(layout_err(format!(
                "the mapping names task marker `{n}` twice"
            )));
        }
    }
    if pairs.len() != config.expected_markers.len() {
        return Err(layout_err(format!(
            "the mapping gives {} markers {:?}, task `{}` has {} markers {:?}",
            pairs.len(),
            names,
            config.task,
            config.expected_markers.len(),
            config.expected_markers
        )));
    }
    if let Some(extra) = names.iter().find(|n| !config.expected_markers.contains(n)) {
        return Err(layout_err(format!(
            "the mapping names `{extra}`, which is not a marker of task `{}` (its markers: {:?})",
            config.task, config.expected_markers
        )));
    }
    Ok(pairs)
}

/// The recording index of `label` (for task marker `name`): the one label equal to it, else,
/// with `strip_prefix` and no exact match, the one equal to it after removing subject
/// prefixes. None or several is an error.
fn find_label(
    labels: &[String],
    name: &str,
    label: &str,
    strip_prefix: bool,
    file: &Path,
) -> Result<usize, ImportError> {
    let exact: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == label).collect();
    let found: Vec<usize> = if exact.is_empty() && strip_prefix {
        (0..labels.len())
            .filter(|&i| strip_subject_prefix(&labels[i]) == strip_subject_prefix(label))
            .collect()
    } else {
        exact
    };
    match found.as_slice() {
        [i] => Ok(*i),
        [] => {
            let shown: Vec<&str> = labels.iter().take(40).map(|s| s.as_str()).collect();
            Err(ImportError::Mapping {
                file: file.to_path_buf(),
                reason: format!(
                    "label `{label}` (for task marker `{name}`) is not in the recording; its \
                     {} labels are: {}{}",
                    labels.len(),
                    shown.join(", "),
                    if labels.len() > 40 { ", ..." } else { "" }
                ),
            })
        }
        many => {
            let names: Vec<&str> = many.iter().map(|&i| labels[i].as_str()).collect();
            Err(ImportError::Mapping {
                file: file.to_path_buf(),
                reason: format!(
                    "label `{label}` (for task marker `{name}`) matches {} labels: {}; give \
                     the full label",
                    many.len(),
                    names.join(", ")
                ),
            })
        }
    }
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn lerp(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    [
        a[0] + s * (b[0] - a[0]),
        a[1] + s * (b[1] - a[1]),
        a[2] + s * (b[2] - a[2]),
    ]
}

/// Imports an already-read recording (module docs); `file` names it in errors and provenance.
/// Each numbered step of the module docs is one stage below.
pub fn import_recording(
    rec: &Recording,
    file: &Path,
    config: &ImportConfig,
) -> Result<(Demo, ImportSummary), ImportError> {
    config.check().map_err(|reason| ImportError::Config {
        file: file.to_path_buf(),
        reason,
    })?;
    let mapping = resolve_mapping(rec, file, config)?;
    let units = resolve_units(rec, file, config)?;
    let mut series = series_in_metres(rec, &mapping, units);
    let span = common_span(&series, &mapping, rec.frame_count(), file)?;
    let (w0, w1) = match config.trim {
        Some(trim) => trim_to_motion(&series, span, trim, rec.rate_hz(), file)?,
        None => span,
    };
    let gaps = fill_gaps(&mut series, (w0, w1), &mapping, rec, config.max_gap, file)?;
    let window = in_task_frame(&series, (w0, w1), &config.frame);
    let times = rec.times();
    let local: Vec<f64> = (w0..=w1).map(|f| times[f] - times[w0]).collect();
    let mut positions = resample(&window, &local, config.rate_hz, file)?;
    let span_s = local[local.len() - 1];
    let steps_dropped = cut_to_horizon(&mut positions, span_s, config, file)?;
    let velocities = central_difference_velocities(&positions, config.rate_hz);
    let tracking_covariance = tracking_covariance(mapping.len(), config.tracking, config.rate_hz);

    let first = rec.first_frame();
    let window_frames = (first + w0 as u64, first + w1 as u64);
    let name = config.demo_name.clone().unwrap_or_else(|| {
        file.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "import".into())
    });
    let demo = Demo {
        format_version: DEMO_FORMAT_VERSION,
        task: config.task.clone(),
        name,
        marker_names: mapping.iter().map(|(n, _, _)| n.clone()).collect(),
        rate_hz: config.rate_hz,
        positions,
        velocities,
        tracking_covariance,
        provenance: Provenance {
            kind: "import".into(),
            source: file.display().to_string(),
            details: provenance_details(rec, units, &mapping, config, window_frames, &gaps),
        },
    };
    demo.validate(None).map_err(|e| ImportError::InvalidDemo {
        file: file.to_path_buf(),
        source: e.into(),
    })?;

    let summary = ImportSummary {
        file: file.to_path_buf(),
        format: rec.format(),
        recording_markers: rec.labels().len(),
        source_rate_hz: rec.rate_hz(),
        source_frames: rec.frame_count(),
        source_units: units,
        window_frames,
        window_s: (times[w0], times[w1]),
        rate_hz: config.rate_hz,
        steps: demo.horizon(),
        steps_dropped,
        duration_s: (demo.horizon() - 1) as f64 / config.rate_hz,
        markers: marker_summaries(&mapping, &demo.positions, &gaps),
        warnings: rec.warnings().to_vec(),
    };
    Ok((demo, summary))
}

/// Step 2: the recording's length unit, the configured one before the file's; a file that
/// states none, or one not recognised, needs it configured.
fn resolve_units(
    rec: &Recording,
    file: &Path,
    config: &ImportConfig,
) -> Result<LengthUnit, ImportError> {
    config
        .units
        .or_else(|| rec.units())
        .ok_or_else(|| ImportError::Units {
            file: file.to_path_buf(),
            reason: if rec.units_label().is_empty() {
                "the file does not state its units; give them (--units mm|cm|m|in)".into()
            } else {
                format!(
                    "the file's units `{}` are not recognised; give them (--units mm|cm|m|in)",
                    rec.units_label()
                )
            },
        })
}

/// Step 2: each mapped marker's samples over every recording frame, scaled to metres
/// (p_m = p × metres per unit).
fn series_in_metres(rec: &Recording, mapping: &[Resolved], units: LengthUnit) -> Vec<Series> {
    let scale = units.metres_per_unit();
    mapping
        .iter()
        .map(|(_, _, i)| {
            (0..rec.frame_count())
                .map(|f| rec.sample(f, *i).map(|p| p.map(|v| v * scale)))
                .collect()
        })
        .collect()
}

/// Whether every mapped marker has a sample in frame `f`.
fn all_present(series: &[Series], f: usize) -> bool {
    series.iter().all(|s| s[f].is_some())
}

/// Step 3: the first and last frames in which every mapped marker is present, within the
/// range where each has been seen at least once; a marker never seen, or no frame with all of
/// them, is an error.
fn common_span(
    series: &[Series],
    mapping: &[Resolved],
    frames: usize,
    file: &Path,
) -> Result<(usize, usize), ImportError> {
    let no_data = |reason: String| ImportError::NoData {
        file: file.to_path_buf(),
        reason,
    };
    let mut lo = 0;
    let mut hi = usize::MAX;
    for ((name, label, _), s) in mapping.iter().zip(series) {
        let first = s.iter().position(|p| p.is_some());
        let last = s.iter().rposition(|p| p.is_some());
        match (first, last) {
            (Some(a), Some(b)) => {
                lo = lo.max(a);
                hi = hi.min(b);
            }
            _ => {
                return Err(no_data(format!(
                    "marker `{name}` (label `{label}`) has no valid sample in {frames} frames"
                )))
            }
        }
    }
    let span_ends = if lo <= hi {
        let first = (lo..=hi).find(|&f| all_present(series, f));
        let last = (lo..=hi).rev().find(|&f| all_present(series, f));
        first.zip(last)
    } else {
        None
    };
    span_ends
        .ok_or_else(|| no_data("the mapped markers are never all visible in the same frame".into()))
}

/// Step 4: the window of `span` around the motion. The motion runs from the first frame where
/// some marker is farther than δ from its position at the span's start to the last frame
/// where some marker is farther than δ from its position at the span's end; the window pads
/// it by `padding_s` each side, clips it to the span, and moves each end outward to the
/// nearest frame where every marker is present.
fn trim_to_motion(
    series: &[Series],
    (lo, hi): (usize, usize),
    trim: TrimConfig,
    rate_hz: f64,
    file: &Path,
) -> Result<(usize, usize), ImportError> {
    let moved = |f: usize, reference: usize| {
        series.iter().any(|s| match (s[f], s[reference]) {
            (Some(p), Some(r)) => distance(p, r) > trim.threshold_m,
            _ => false,
        })
    };
    let start = (lo..=hi).find(|&f| moved(f, lo));
    let end = (lo..=hi).rev().find(|&f| moved(f, hi));
    let (a, b) = match (start, end) {
        (Some(a), Some(b)) => (a.min(b), a.max(b)),
        _ => {
            return Err(ImportError::NoMotion {
                file: file.to_path_buf(),
                threshold_m: trim.threshold_m,
            })
        }
    };
    let pad = (trim.padding_s * rate_hz).round() as usize;
    let mut w0 = a.saturating_sub(pad).max(lo);
    let mut w1 = b.saturating_add(pad).min(hi);
    while !all_present(series, w0) {
        w0 -= 1;
    }
    while !all_present(series, w1) {
        w1 += 1;
    }
    Ok((w0, w1))
}

/// Step 5: fills each run of missing frames inside the window by linear interpolation in
/// time between its neighbours, p(t) = p0 + (t - t0) / (t1 - t0) (p1 - p0); a run longer than
/// `max_gap` is an error. Returns the filled gaps per marker.
fn fill_gaps(
    series: &mut [Series],
    (w0, w1): (usize, usize),
    mapping: &[Resolved],
    rec: &Recording,
    max_gap: GapLimit,
    file: &Path,
) -> Result<Vec<Vec<FilledGap>>, ImportError> {
    let limit = max_gap.frames(rec.rate_hz());
    let times = rec.times();
    let mut gaps: Vec<Vec<FilledGap>> = vec![Vec::new(); mapping.len()];
    for (m, s) in series.iter_mut().enumerate() {
        let mut f = w0;
        while f <= w1 {
            if s[f].is_some() {
                f += 1;
                continue;
            }
            let a = f;
            while s[f].is_none() {
                f += 1;
            }
            let b = f - 1;
            let len = b - a + 1;
            if len > limit {
                return Err(ImportError::GapTooLong {
                    file: file.to_path_buf(),
                    marker: mapping[m].0.clone(),
                    label: mapping[m].1.clone(),
                    first_frame: rec.first_frame() + a as u64,
                    last_frame: rec.first_frame() + b as u64,
                    frames: len,
                    seconds: len as f64 / rec.rate_hz(),
                    limit_frames: limit,
                });
            }
            let (p0, p1) = match (s[a - 1], s[b + 1]) {
                (Some(p0), Some(p1)) => (p0, p1),
                _ => {
                    return Err(ImportError::NoData {
                        file: file.to_path_buf(),
                        reason: "internal: a gap without neighbours".into(),
                    })
                }
            };
            let (t0, t1) = (times[a - 1], times[b + 1]);
            for (g, slot) in s.iter_mut().enumerate().take(b + 1).skip(a) {
                *slot = Some(lerp(p0, p1, (times[g] - t0) / (t1 - t0)));
            }
            gaps[m].push(FilledGap {
                first_frame: rec.first_frame() + a as u64,
                last_frame: rec.first_frame() + b as u64,
            });
        }
    }
    Ok(gaps)
}

/// Step 6: the window's frames, `[frame][marker]`, in the task frame p_task = R p + t (the
/// centroid rule resolves R and t on the window's first frame).
fn in_task_frame(
    series: &[Series],
    (w0, w1): (usize, usize),
    frame: &FrameSpec,
) -> Vec<Vec<[f64; 3]>> {
    let window: Vec<Vec<[f64; 3]>> = (w0..=w1)
        .map(|f| series.iter().map(|s| s[f].unwrap_or_default()).collect())
        .collect();
    let (rotation, translation) = frame.resolve(&window[0]);
    window
        .into_iter()
        .map(|row| {
            row.into_iter()
                .map(|p| apply(&rotation, &translation, p))
                .collect()
        })
        .collect()
}

/// Step 7: the window resampled at t_k = k / rate_hz, k = 0 .. floor(duration × rate_hz),
/// by linear interpolation between the source frames around t_k (`local` holds their times
/// from the window start); a source frame within 1e-9 of t_k is taken as it is. More than
/// [`MAX_STEPS`] steps is an error.
fn resample(
    window: &[Vec<[f64; 3]>],
    local: &[f64],
    rate_hz: f64,
    file: &Path,
) -> Result<Vec<Vec<[f64; 3]>>, ImportError> {
    let span = local[local.len() - 1];
    let available = (span * rate_hz + 1e-9).floor() + 1.0;
    if available > MAX_STEPS as f64 {
        return Err(ImportError::Config {
            file: file.to_path_buf(),
            reason: format!(
                "{span} s at {rate_hz} Hz would give {available} steps, more than {MAX_STEPS}"
            ),
        });
    }
    let available = available as usize;
    let mut positions: Vec<Vec<[f64; 3]>> = Vec::with_capacity(available);
    for k in 0..available {
        let t = k as f64 / rate_hz;
        let j = local.partition_point(|&x| x <= t).saturating_sub(1);
        let row = if j + 1 >= local.len() {
            window[local.len() - 1].clone()
        } else {
            let s = (t - local[j]) / (local[j + 1] - local[j]);
            if s <= 1e-9 {
                window[j].clone()
            } else if s >= 1.0 - 1e-9 {
                window[j + 1].clone()
            } else {
                window[j]
                    .iter()
                    .zip(&window[j + 1])
                    .map(|(&p, &q)| lerp(p, q, s))
                    .collect()
            }
        };
        positions.push(row);
    }
    Ok(positions)
}

/// Step 8: with a horizon T, fewer than T steps is an error and the steps past T are cut.
/// Returns how many were cut; `span_s` is the window's duration, for the error.
fn cut_to_horizon(
    positions: &mut Vec<Vec<[f64; 3]>>,
    span_s: f64,
    config: &ImportConfig,
    file: &Path,
) -> Result<usize, ImportError> {
    let Some(horizon) = config.horizon else {
        return Ok(0);
    };
    if positions.len() < horizon {
        return Err(ImportError::TooShort {
            file: file.to_path_buf(),
            steps: positions.len(),
            rate_hz: config.rate_hz,
            duration_s: span_s,
            horizon,
            needed_s: (horizon - 1) as f64 / config.rate_hz,
        });
    }
    let dropped = positions.len() - horizon;
    positions.truncate(horizon);
    Ok(dropped)
}

/// Step 10: the diagonal tracking covariance Σ of `markers` markers' 6-number states,
/// σ_p² on the 3 m positions and σ_v² on the 3 m velocities (σ_v = σ_p × rate by default).
fn tracking_covariance(markers: usize, tracking: TrackingStd, rate_hz: f64) -> Vec<Vec<f64>> {
    let sp = tracking.position_m;
    let sv = tracking.velocity_m_per_s.unwrap_or(sp * rate_hz);
    let d = 6 * markers;
    (0..d)
        .map(|i| {
            let mut row = vec![0.0; d];
            row[i] = if i < 3 * markers { sp * sp } else { sv * sv };
            row
        })
        .collect()
}

/// The provenance details written into the demo: the source's format, rate, frames and
/// units, the mapping, the frame, the imported window and how many gaps were filled.
fn provenance_details(
    rec: &Recording,
    units: LengthUnit,
    mapping: &[Resolved],
    config: &ImportConfig,
    window_frames: (u64, u64),
    gaps: &[Vec<FilledGap>],
) -> serde_json::Map<String, serde_json::Value> {
    let mut details = serde_json::Map::new();
    details.insert("source_format".into(), json!(rec.format().to_string()));
    details.insert("source_rate_hz".into(), json!(rec.rate_hz()));
    details.insert("source_frames".into(), json!(rec.frame_count()));
    details.insert("source_units".into(), json!(units.symbol()));
    details.insert(
        "marker_map".into(),
        serde_json::Value::Object(
            mapping
                .iter()
                .map(|(n, l, _)| (n.clone(), json!(l)))
                .collect(),
        ),
    );
    details.insert("frame".into(), json!(config.frame.to_string()));
    details.insert(
        "window_frames".into(),
        json!([window_frames.0, window_frames.1]),
    );
    details.insert(
        "gaps_filled".into(),
        json!(gaps.iter().map(Vec::len).sum::<usize>()),
    );
    details
}

/// Per task marker, for the summary: its label, its filled gaps, its range of motion
/// (max - min per coordinate) and its largest displacement max_t |p_t - p_0|.
fn marker_summaries(
    mapping: &[Resolved],
    positions: &[Vec<[f64; 3]>],
    gaps: &[Vec<FilledGap>],
) -> Vec<MarkerSummary> {
    mapping
        .iter()
        .enumerate()
        .map(|(k, (name, label, _))| {
            let mut lo = [f64::INFINITY; 3];
            let mut hi = [f64::NEG_INFINITY; 3];
            let mut max_displacement: f64 = 0.0;
            for row in positions {
                let p = row[k];
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
                max_displacement = max_displacement.max(distance(p, positions[0][k]));
            }
            MarkerSummary {
                name: name.clone(),
                label: label.clone(),
                gaps_filled: gaps[k].clone(),
                range_of_motion_m: [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]],
                max_displacement_m: max_displacement,
            }
        })
        .collect()
}
