//! Regenerates the shipped demonstrations in `demos/` the way a person makes them: the object
//! is moved kinematically in its hand-sim scene along a minimum-jerk path, its markers are
//! "captured" at 120 Hz with motion-capture noise, and the recording goes through the same
//! import pipeline as a real one (resampling to the control rate, velocities, validation).
//!
//! `cargo run --release -p mocap --example make_demos -- [OUT_DIR]` (default `demos`).
//! Deterministic: the noise of each demonstration is seeded by its name.

use hand_sim::scene::{BOTTLE_LIFT_DURATION_S, BOTTLE_LIFT_M, BOTTLE_LIFT_START_S};
use hand_sim::{HandParams, Scene, Task};
use lfd_core::Environment;
use mocap::{import_recording, ImportConfig, LengthUnit, Recording, SourceFormat};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::path::{Path, PathBuf};

/// The capture rate of the synthetic motion capture (Hz).
const CAPTURE_RATE_HZ: f64 = 120.0;

/// s(τ) = 10τ³ - 15τ⁴ + 6τ⁵ on [0, 1], 0 before and 1 after: the minimum-jerk profile.
fn minimum_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// One demonstration to make: the scene condition whose object placement it uses, and the
/// object configuration q(t) over time.
struct DemoSpec {
    task: Task,
    name: &'static str,
    condition: &'static str,
    description: &'static str,
    path: Box<dyn Fn(f64) -> Vec<f64>>,
}

fn specs() -> Vec<DemoSpec> {
    let turn = |to_deg: f64| -> Box<dyn Fn(f64) -> Vec<f64>> {
        Box::new(move |t| vec![to_deg.to_radians() * minimum_jerk((t - 0.6) / 2.4)])
    };
    let push = || -> Box<dyn Fn(f64) -> Vec<f64>> {
        Box::new(|t| vec![0.084 * minimum_jerk((t - 0.6) / 2.4), 0.0, 0.0])
    };
    vec![
        DemoSpec {
            task: Task::Valve,
            name: "clockwise",
            condition: "train_cw",
            description: "valve at its standard place turned 35 degrees clockwise",
            path: turn(-35.0),
        },
        DemoSpec {
            task: Task::Valve,
            name: "anticlockwise",
            condition: "train_ccw",
            description: "valve at its standard place turned 35 degrees anticlockwise",
            path: turn(35.0),
        },
        DemoSpec {
            task: Task::Valve,
            name: "anticlockwise_elsewhere",
            condition: "train_elsewhere",
            description: "valve placed 4 cm along +x, turned 35 degrees anticlockwise",
            path: turn(35.0),
        },
        DemoSpec {
            task: Task::Abacus,
            name: "push_at_index",
            condition: "yellow_at_index",
            description: "yellow bead pushed 8.4 cm, abacus at the index finger's placement",
            path: push(),
        },
        DemoSpec {
            task: Task::Abacus,
            name: "push_at_middle",
            condition: "yellow_at_middle",
            description: "yellow bead pushed 8.4 cm, abacus at the middle finger's placement",
            path: push(),
        },
        DemoSpec {
            task: Task::Abacus,
            name: "push_at_ring",
            condition: "yellow_at_ring",
            description: "yellow bead pushed 8.4 cm, abacus at the ring finger's placement",
            path: push(),
        },
        DemoSpec {
            task: Task::Bottle,
            name: "lift",
            condition: "train_centre",
            description: "bottle lifted with the arm's scripted lift",
            path: Box::new(|t| {
                vec![BOTTLE_LIFT_M * minimum_jerk((t - BOTTLE_LIFT_START_S) / BOTTLE_LIFT_DURATION_S)]
            }),
        },
    ]
}

/// FNV-1a of the name: the noise seed of a demonstration.
fn seed_of(name: &str) -> u64 {
    name.bytes()
        .fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

fn make(spec: &DemoSpec, out_dir: &Path) -> Result<PathBuf, String> {
    let scene = Scene::new(spec.task, HandParams::default()).map_err(|e| e.to_string())?;
    let condition = scene.condition_index(spec.condition).map_err(|e| e.to_string())?;
    let horizon = scene.horizon();
    let rate = scene.control_rate_hz();
    let labels: Vec<String> = scene.layout().marker_names().to_vec();
    // Capture a little past the last control step so that resampling has data to the end.
    let frames = ((horizon as f64 / rate) * CAPTURE_RATE_HZ).ceil() as usize + 1;
    let noise = Normal::new(0.0, scene.mocap_noise_m()).map_err(|e| e.to_string())?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed_of(spec.name));
    let mut times = Vec::with_capacity(frames);
    let mut samples = Vec::with_capacity(frames);
    for f in 0..frames {
        let t = f as f64 / CAPTURE_RATE_HZ;
        let markers = scene
            .markers_at(condition, &(spec.path)(t))
            .map_err(|e| e.to_string())?;
        times.push(t);
        samples.push(
            markers
                .iter()
                .map(|p| Some(p.map(|v| (v + noise.sample(&mut rng)) * 1000.0)))
                .collect(),
        );
    }
    let recording = Recording::new(
        SourceFormat::PlainCsv,
        labels.clone(),
        CAPTURE_RATE_HZ,
        0,
        times,
        samples,
        "mm".into(),
    )?;
    let mut config = ImportConfig::new(spec.task.name(), labels);
    config.demo_name = Some(spec.name.into());
    config.horizon = Some(horizon);
    config.rate_hz = rate;
    config.units = Some(LengthUnit::Millimetre);
    // The demonstration starts at the episode's start: no trimming to the motion.
    config.trim = None;
    let source = PathBuf::from(format!(
        "synthetic capture: {} ({} at {CAPTURE_RATE_HZ} Hz, noise {} m)",
        spec.description,
        spec.condition,
        scene.mocap_noise_m()
    ));
    let (mut demo, _) = import_recording(&recording, &source, &config).map_err(|e| e.to_string())?;
    demo.provenance.kind = "synthetic".into();
    demo.provenance.details.insert(
        "generator".into(),
        "cargo run --release -p mocap --example make_demos".into(),
    );
    demo.provenance
        .details
        .insert("noise_seed".into(), seed_of(spec.name).into());
    let dir = out_dir.join(spec.task.name());
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let path = dir.join(format!("{}.json", spec.name));
    mocap::write_demo_atomic(&path, &demo).map_err(|e| e.to_string())?;
    Ok(path)
}

fn main() {
    let out_dir = PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "demos".into()));
    for spec in specs() {
        match make(&spec, &out_dir) {
            Ok(path) => println!("wrote {}", path.display()),
            Err(e) => {
                eprintln!("make_demos: {}: {e}", spec.name);
                std::process::exit(1);
            }
        }
    }
}
