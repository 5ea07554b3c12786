//! `gps-cli import-demo`: a real motion-capture recording (C3D, OptiTrack Motive CSV or plain
//! CSV) into a demonstration for a task, through the mocap crate's import pipeline.

use clap::Args;
use lfd_core::Environment;
use std::path::PathBuf;

use crate::error::CliError;

#[derive(Args)]
pub struct ImportArgs {
    /// The recording (.c3d or .csv).
    pub file: PathBuf,
    /// The task whose markers and horizon the demonstration must fit (not needed with --list).
    #[arg(long, required_unless_present = "list", value_parser = crate::cli_values::task())]
    pub task: Option<hand_sim::Task>,
    /// Marker mapping NAME=LABEL,... (task marker name = recording label); default: same names.
    #[arg(long)]
    pub markers: Option<String>,
    /// The task frame: identity, rigid:r11,...,r33,tx,ty,tz or centroid[:ox,oy,oz[:r11,...,r33]].
    #[arg(long, default_value = "identity")]
    pub frame: mocap::FrameSpec,
    /// Units of the recording when the file does not state them (mm, cm, m, in).
    #[arg(long)]
    pub units: Option<mocap::LengthUnit>,
    /// The longest gap filled by interpolation, in seconds.
    #[arg(long, default_value_t = 0.2)]
    pub max_gap_s: f64,
    /// Motion threshold (m) for trimming to the motion; 0 disables trimming.
    #[arg(long, default_value_t = 0.01)]
    pub trim_threshold_m: f64,
    /// Standard deviation (m) of the tracking covariance on positions.
    #[arg(long, default_value_t = 0.01)]
    pub tracking_std_m: f64,
    /// The demonstration's name (default: the file stem).
    #[arg(long)]
    pub name: Option<String>,
    /// Output file (default: FILE with extension .demo.json).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print what would be written (markers, rate, duration, gaps, range of motion); write nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Print the recording's markers, rate, frame count and units, and exit.
    #[arg(long)]
    pub list: bool,
}

/// Prints the reader's warnings about `file` on stderr, so that `--list` and `--dry-run` keep
/// their stdout for scripts.
fn warn(file: &std::path::Path, warnings: &[String]) {
    for w in warnings {
        eprintln!("gps-cli: warning: {}: {w}", file.display());
    }
}

/// Runs `gps-cli import-demo`.
pub fn run(args: &ImportArgs) -> Result<(), CliError> {
    if args.list {
        let info = mocap::list(&args.file)?;
        warn(&args.file, &info.warnings);
        crate::stdout::write(&info.to_string())?;
        return Ok(());
    }
    let task = args
        .task
        .ok_or_else(|| CliError::Usage("import-demo: --task is needed without --list".into()))?;
    let scene =
        hand_sim::Scene::new(task, hand_sim::HandParams::default()).map_err(CliError::simulator)?;
    let mut config = mocap::ImportConfig::new(task.name(), scene.layout().marker_names().to_vec());
    config.horizon = Some(scene.horizon());
    config.rate_hz = scene.control_rate_hz();
    config.demo_name = args.name.clone();
    config.units = args.units;
    config.frame = args.frame.clone();
    if !(args.max_gap_s >= 0.0 && args.max_gap_s.is_finite()) {
        return Err(CliError::Usage(format!(
            "--max-gap-s: expected a non-negative number, got {}",
            args.max_gap_s
        )));
    }
    config.max_gap = mocap::GapLimit::Seconds(args.max_gap_s);
    config.trim = if args.trim_threshold_m > 0.0 {
        Some(mocap::TrimConfig {
            threshold_m: args.trim_threshold_m,
            ..config.trim.unwrap_or(mocap::TrimConfig {
                threshold_m: 0.01,
                padding_s: 0.5,
            })
        })
    } else {
        None
    };
    if !(args.tracking_std_m > 0.0 && args.tracking_std_m.is_finite()) {
        return Err(CliError::Usage(format!(
            "--tracking-std-m: expected a positive number, got {}",
            args.tracking_std_m
        )));
    }
    config.tracking.position_m = args.tracking_std_m;
    if let Some(map) = &args.markers {
        config.marker_map = mocap::ImportConfig::parse_marker_map(map)
            .map_err(|e| CliError::Usage(format!("--markers: {e}")))?;
    }
    let (demo, summary) = mocap::import(&args.file, &config)?;
    warn(&args.file, &summary.warnings);
    if args.dry_run {
        crate::stdout::write(&summary.to_string())?;
        return Ok(());
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.file.with_extension("demo.json"));
    mocap::write_demo_atomic(&out, &demo)?;
    crate::stdout::write(&format!(
        "wrote {} ({} steps at {} Hz, markers {:?})\n",
        out.display(),
        demo.horizon(),
        demo.rate_hz,
        demo.marker_names
    ))?;
    Ok(())
}
