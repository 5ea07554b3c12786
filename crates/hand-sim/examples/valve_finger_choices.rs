//! Which finger motions turn the valve at which placement: every non-empty set of the four
//! finger chambers, inflated open-loop as hand-sim's scripted valve sequences are (fully open
//! for 2 s, then held), from every valve placement, 3 seeded rollouts each. One JSON line per
//! finger set: {"fingers", "rotation_deg": {placement: signed mean}, "turns_everywhere"}, where
//! `turns_everywhere` says whether the mean |rotation| is at least 20° at every placement.
//!
//! The paper's valve has the property "varying wrist positions along the lever require
//! different finger motions to rotate it": then no finger set turns it everywhere.
//!
//! Run with `cargo run --release -p hand-sim --example valve_finger_choices [-- --dt S
//! --iterations N]` (a candidate physics setting; defaults: `HandParams::default()`).

use hand_sim::scene::horizon;
use hand_sim::scripted::{OpenLoop, OPEN};
use hand_sim::Measure;
use hand_sim::{Scene, Task, CHAMBERS};
use lfd_core::Environment;
use serde_json::json;

const FINGERS: [&str; 4] = ["index", "middle", "ring", "little"];
/// Control steps the chambers are open (2 s at 5 Hz), as in the scripted sequences.
const INFLATE_STEPS: usize = 10;
const SEEDS: u64 = 3;
/// The rotation the claims ask of a method at every test placement (degrees).
const TURNED_DEG: f64 = 20.0;

#[path = "common/physics_args.rs"]
mod physics_args;
use physics_args::params_from_args;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let scene = Scene::new(Task::Valve, params_from_args()?)?;
    for mask in 1u32..16 {
        let fingers: Vec<usize> = (0..4).filter(|f| mask & (1 << f) != 0).collect();
        let actions = (0..horizon(Task::Valve))
            .map(|t| {
                let mut a = vec![0.0; CHAMBERS];
                if t < INFLATE_STEPS {
                    for &f in &fingers {
                        a[f] = OPEN;
                    }
                }
                a
            })
            .collect();
        let policy = OpenLoop::new(actions)?;
        let mut rotation = serde_json::Map::new();
        let mut everywhere = true;
        for (c, info) in scene.conditions().iter().enumerate() {
            let mut sum = 0.0;
            for seed in 0..SEEDS {
                let (_, measures) = scene.rollout_measured(c, &policy, seed)?;
                sum += measures[Measure::RotationDeg.name()];
            }
            let mean = sum / SEEDS as f64;
            everywhere &= mean.abs() >= TURNED_DEG;
            rotation.insert(info.name.clone(), json!((mean * 10.0).round() / 10.0));
        }
        let names: Vec<&str> = fingers.iter().map(|&f| FINGERS[f]).collect();
        println!(
            "{}",
            json!({"fingers": names, "rotation_deg": rotation, "turns_everywhere": everywhere})
        );
    }
    Ok(())
}
