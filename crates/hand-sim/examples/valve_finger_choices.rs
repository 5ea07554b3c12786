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
//! With `--thumb`, the sets are of the three thumb chambers instead (abduction, base,
//! distal), inflated the same way: whether the thumb reaches the lever anywhere.

use hand_sim::scripted::{inflate_then_hold, OpenLoop};
use hand_sim::Measure;
use hand_sim::{Scene, Task};
use lfd_core::Environment;
use serde_json::json;

/// The finger chambers (0..4) and the thumb's (4..7), in action order.
const FINGERS: [usize; 4] = [0, 1, 2, 3];
const THUMB: [usize; 3] = [4, 5, 6];
/// Control steps the chambers are open (2 s at 5 Hz), as in the scripted sequences.
const INFLATE_STEPS: usize = 10;
const SEEDS: u64 = 3;
/// The rotation the claims ask of a method at every test placement (degrees).
const TURNED_DEG: f64 = 20.0;

#[path = "common/physics_args.rs"]
mod physics_args;
use physics_args::params_and_flags;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (params, flags) = params_and_flags(&["--thumb"])?;
    let scene = Scene::new(Task::Valve, params)?;
    let group: &[usize] = if flags.is_empty() { &FINGERS } else { &THUMB };
    for mask in 1u32..(1 << group.len()) {
        let fingers: Vec<usize> = (0..group.len())
            .filter(|i| mask & (1 << i) != 0)
            .map(|i| group[i])
            .collect();
        let policy = OpenLoop::new(inflate_then_hold(Task::Valve, &fingers, INFLATE_STEPS))?;
        let mut rotation = serde_json::Map::new();
        let mut everywhere = true;
        for (c, info) in scene.conditions().iter().enumerate() {
            let mut sum = 0.0;
            for seed in 0..SEEDS {
                let (_, measures) = scene.rollout_measured(c, &policy, seed)?;
                sum += measures[&Measure::RotationDeg];
            }
            let mean = sum / SEEDS as f64;
            everywhere &= mean.abs() >= TURNED_DEG;
            rotation.insert(info.name.clone(), json!((mean * 10.0).round() / 10.0));
        }
        let names: Vec<&str> = fingers
            .iter()
            .map(|&f| hand_sim::CHAMBER_NAMES[f])
            .collect();
        println!(
            "{}",
            json!({"fingers": names, "rotation_deg": rotation, "turns_everywhere": everywhere})
        );
    }
    Ok(())
}
