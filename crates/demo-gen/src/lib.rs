//! The shipped demonstrations (docs/design.md 6), made the way a person makes them: the
//! object is moved kinematically along a minimum-jerk path in its hand-sim scene, its markers
//! are captured at [`CAPTURE_RATE_HZ`] with the scene's motion-capture noise (independent
//! N(0, σ²) per coordinate, σ = `Scene::mocap_noise_m`, from a ChaCha8 generator seeded per
//! demonstration), and the capture goes through the same importer as a real recording
//! ([`mocap::import_recording`]: resampling to the control rate, central-difference
//! velocities, the default tracking covariance). Regenerating gives identical files.

use std::path::{Path, PathBuf};

use hand_sim::{HandParams, Scene, Task};
use lfd_core::{Demo, Environment};
use mocap::{import_recording, GapLimit, ImportConfig, LengthUnit, Recording, SourceFormat};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde_json::json;
use thiserror::Error;

/// Marker capture rate of the simulated motion-capture system, Hz.
pub const CAPTURE_RATE_HZ: f64 = 120.0;

/// The command that regenerates the shipped files (written into their provenance).
pub const COMMAND: &str = "cargo run --release -p demo-gen -- demos";

/// Why a demonstration could not be generated or written.
#[derive(Debug, Error)]
pub enum GenError {
    #[error("demonstration `{task}/{name}`: scene: {source}")]
    Scene {
        task: String,
        name: String,
        source: Box<hand_sim::SimError>,
    },
    #[error("demonstration `{task}/{name}`: {source}")]
    Import {
        task: String,
        name: String,
        source: Box<mocap::ImportError>,
    },
    /// The simulated capture is not a valid recording or demonstration: `source` is the
    /// demonstration's failed check, or a message saying what is wrong with the recording.
    #[error("demonstration `{task}/{name}`: capture: {source}")]
    Capture {
        task: String,
        name: String,
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error("{}: cannot create the directory: {source}", dir.display())]
    Dir {
        dir: PathBuf,
        source: std::io::Error,
    },
}

/// One shipped demonstration: the object of `condition` moves from `from_q` to `to_q` (the
/// scene's `object_dofs`) by s(τ) = 10τ³ - 15τ⁴ + 6τ⁵, τ = (t - start_s) / duration_s clipped to
/// [0, 1].
#[derive(Debug, Clone, PartialEq)]
pub struct DemoSpec {
    pub task: Task,
    pub name: &'static str,
    pub condition: &'static str,
    pub from_q: Vec<f64>,
    pub to_q: Vec<f64>,
    pub start_s: f64,
    pub duration_s: f64,
    /// Seeds the capture noise.
    pub seed: u64,
}

/// Minimum-jerk progress s(τ) on [0, 1].
pub fn minimum_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

impl DemoSpec {
    /// The object configuration at time `t_s`.
    pub fn object_q(&self, t_s: f64) -> Vec<f64> {
        let s = minimum_jerk((t_s - self.start_s) / self.duration_s);
        self.from_q
            .iter()
            .zip(&self.to_q)
            .map(|(a, b)| a + s * (b - a))
            .collect()
    }
}

/// The shipped set: valve turned about 35° clockwise and anticlockwise at its standard place
/// and anticlockwise placed elsewhere; the yellow abacus bead pushed 8.4 cm at each of the three
/// placements, the other beads still; the bottle lifted with the arm's scripted lift (0.1 m,
/// minimum jerk from 8 s over 2 s, the scene's own lift profile).
pub fn shipped_specs() -> Vec<DemoSpec> {
    let turn = 35f64.to_radians();
    let valve = |name, condition, angle: f64, seed| DemoSpec {
        task: Task::Valve,
        name,
        condition,
        from_q: vec![0.0],
        to_q: vec![angle],
        start_s: 0.6,
        duration_s: 3.0,
        seed,
    };
    let abacus = |name, condition, seed| DemoSpec {
        task: Task::Abacus,
        name,
        condition,
        from_q: vec![0.0; 3],
        to_q: vec![0.084, 0.0, 0.0],
        start_s: 0.6,
        duration_s: 3.0,
        seed,
    };
    vec![
        valve("clockwise", "train_cw", -turn, 1),
        valve("anticlockwise", "train_ccw", turn, 2),
        valve("anticlockwise_elsewhere", "train_elsewhere", turn, 3),
        abacus("yellow_at_index", "yellow_at_index", 4),
        abacus("yellow_at_middle", "yellow_at_middle", 5),
        abacus("yellow_at_ring", "yellow_at_ring", 6),
        DemoSpec {
            task: Task::Bottle,
            name: "lift",
            condition: "train_centre",
            from_q: vec![0.0],
            to_q: vec![hand_sim::scene::BOTTLE_LIFT_M],
            start_s: hand_sim::scene::BOTTLE_LIFT_START_S,
            duration_s: hand_sim::scene::BOTTLE_LIFT_DURATION_S,
            seed: 7,
        },
    ]
}

/// Captures and imports one demonstration in the scene of its task (default hand parameters):
/// the scripted object motion seen by noisy motion capture ([`capture`]), imported at the
/// task's control rate and horizon, with the synthesis recorded in its provenance.
pub fn generate(spec: &DemoSpec) -> Result<Demo, GenError> {
    let (task, name) = (spec.task.name().to_string(), spec.name.to_string());
    let scene = Scene::new(spec.task, HandParams::default()).map_err(|e| scene_error(spec, e))?;
    let condition = scene
        .condition_index(spec.condition)
        .map_err(|e| scene_error(spec, e))?;
    let rec = capture(spec, &scene, condition)?;
    let mut config = ImportConfig::new(task.clone(), scene.layout().marker_names().to_vec());
    config.demo_name = Some(name.clone());
    config.horizon = Some(scene.horizon());
    config.rate_hz = scene.control_rate_hz();
    config.units = Some(LengthUnit::Metre);
    config.trim = None;
    config.max_gap = GapLimit::Frames(0);
    let source = PathBuf::from(format!("{task}/{name}"));
    let (mut demo, _) =
        import_recording(&rec, &source, &config).map_err(|source| GenError::Import {
            task: task.clone(),
            name: name.clone(),
            source: Box::new(source),
        })?;
    record_synthesis(&mut demo, spec, &scene);
    demo.validate(Some(scene.layout()))
        .map_err(|e| GenError::Capture {
            task: task.clone(),
            name: name.clone(),
            source: e.into(),
        })?;
    Ok(demo)
}

/// The scene error of `spec`'s demonstration.
fn scene_error(spec: &DemoSpec, source: hand_sim::SimError) -> GenError {
    GenError::Scene {
        task: spec.task.name().to_string(),
        name: spec.name.to_string(),
        source: Box::new(source),
    }
}

/// The motion capture of the demonstration: the markers at the object configuration q(t) of
/// the spec's path, at `CAPTURE_RATE_HZ` over the task's horizon ((T - 1) / rate seconds),
/// each coordinate plus N(0, σ²) with σ the scene's motion-capture noise, drawn in frame,
/// marker and coordinate order from the spec's seed.
fn capture(spec: &DemoSpec, scene: &Scene, condition: usize) -> Result<Recording, GenError> {
    let horizon = scene.horizon();
    let rate = scene.control_rate_hz();
    let markers: Vec<String> = scene.layout().marker_names().to_vec();
    let frames = ((horizon - 1) as f64 / rate * CAPTURE_RATE_HZ).round() as usize + 1;
    let noise = scene.mocap_noise_m();
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let mut times = Vec::with_capacity(frames);
    let mut samples = Vec::with_capacity(frames);
    for f in 0..frames {
        let t = f as f64 / CAPTURE_RATE_HZ;
        let clean = scene
            .markers_at(condition, &spec.object_q(t))
            .map_err(|e| scene_error(spec, e))?;
        let row = clean
            .into_iter()
            .map(|p| {
                let mut q = p;
                for v in &mut q {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    *v += noise * z;
                }
                Some(q)
            })
            .collect();
        times.push(t);
        samples.push(row);
    }
    Recording::new(
        SourceFormat::Synthetic,
        markers,
        CAPTURE_RATE_HZ,
        0,
        times,
        samples,
        "m".into(),
    )
    .map_err(|reason| GenError::Capture {
        task: spec.task.name().to_string(),
        name: spec.name.to_string(),
        source: reason.into(),
    })
}

/// Marks the imported demo as synthetic and records how it was made: the condition, the
/// object's path (minimum jerk from `from_q` to `to_q`), the capture rate and the noise.
fn record_synthesis(demo: &mut Demo, spec: &DemoSpec, scene: &Scene) {
    demo.provenance.kind = "synthetic".into();
    demo.provenance.source = COMMAND.into();
    let details = &mut demo.provenance.details;
    details.insert("condition".into(), json!(spec.condition));
    details.insert("object_dofs".into(), json!(scene.object_dofs()));
    details.insert("from_q".into(), json!(spec.from_q));
    details.insert("to_q".into(), json!(spec.to_q));
    details.insert("path".into(), json!("minimum jerk"));
    details.insert("start_s".into(), json!(spec.start_s));
    details.insert("duration_s".into(), json!(spec.duration_s));
    details.insert("capture_rate_hz".into(), json!(CAPTURE_RATE_HZ));
    details.insert("mocap_noise_m".into(), json!(scene.mocap_noise_m()));
    details.insert("noise_seed".into(), json!(spec.seed));
}

/// Generates every shipped demonstration into `out_dir/<task>/<name>.json` (atomic writes) and
/// returns the paths written.
pub fn write_shipped(out_dir: &Path) -> Result<Vec<PathBuf>, GenError> {
    let mut written = Vec::new();
    for spec in shipped_specs() {
        let demo = generate(&spec)?;
        let dir = out_dir.join(spec.task.name());
        std::fs::create_dir_all(&dir).map_err(|source| GenError::Dir {
            dir: dir.clone(),
            source,
        })?;
        let path = dir.join(format!("{}.json", spec.name));
        mocap::write_demo_atomic(&path, &demo).map_err(|source| GenError::Import {
            task: spec.task.name().into(),
            name: spec.name.into(),
            source: Box::new(source),
        })?;
        written.push(path);
    }
    Ok(written)
}
