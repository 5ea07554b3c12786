//! Which open-loop grasps hold the bottle where: every set of the six closing chambers (the
//! four fingers, the thumb's base and distal flexion) with at least two fingers and a thumb
//! flexion chamber, fully open for 2 s and then either held with closed valves (the scripted
//! `grasp`) or, with `--keep`, kept open to the end (what a controller whose mean stays
//! positive does). The thumb's abduction chamber stays closed at atmosphere, as in the
//! scripted grasp. From every training and validation placement, never a test placement, 10
//! seeded rollouts each. One JSON line per chamber set: {"chambers", "keep", "held_pct":
//! {placement: % of rollouts held}, "min_pct"}.
//!
//! It answers whether a placement where learning falls short of a 9-in-10 hold is reachable
//! from this hand at all, and by which grasp (issue 29's feasibility question for the bottle).
//!
//! `cargo run --release -p hand-sim --example bottle_grasp_choices -- [--keep]
//! [--dt S --iterations N]`.

use hand_sim::scene::horizon;
use hand_sim::scripted::{inflate_then_hold, OpenLoop};
use hand_sim::Measure;
use hand_sim::{Scene, Task, CHAMBER_NAMES};
use lfd_core::Split;
use serde_json::json;

/// The closing chambers in action order: index, middle, ring, little, thumb base, thumb distal.
const CLOSING: [usize; 6] = [0, 1, 2, 3, 5, 6];
/// Control steps the chambers are open (2 s at 5 Hz), as in the scripted grasp.
const INFLATE_STEPS: usize = 10;

/// Rollouts per chamber set and placement.
const SEEDS: u64 = 10;

#[path = "common/physics_args.rs"]
mod physics_args;
use physics_args::params_and_flags;

/// The grasp of `chambers`: open for `INFLATE_STEPS`, then closed or, if `keep`, open to the end.
fn grasp(chambers: &[usize], keep: bool) -> Result<OpenLoop, hand_sim::SimError> {
    let steps = if keep {
        horizon(Task::Bottle)
    } else {
        INFLATE_STEPS
    };
    OpenLoop::new(inflate_then_hold(Task::Bottle, chambers, steps))
}

/// The chamber sets that can hold the bottle between thumb and fingers: at least two fingers
/// and at least one thumb flexion chamber (a set without opposition pushes the bottle over),
/// the largest first; 33 of the 63 non-empty sets.
fn grasping_sets() -> Vec<Vec<usize>> {
    let mut sets: Vec<Vec<usize>> = (1u32..(1 << CLOSING.len()))
        .map(|mask| {
            (0..CLOSING.len())
                .filter(|i| mask & (1 << i) != 0)
                .map(|i| CLOSING[i])
                .collect::<Vec<usize>>()
        })
        .filter(|set| {
            let fingers = set.iter().filter(|&&c| c < 4).count();
            fingers >= 2 && fingers < set.len()
        })
        .collect();
    sets.sort_by_key(|set| std::cmp::Reverse(set.len()));
    sets
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (params, flags) = params_and_flags(&["--keep"])?;
    let keep = !flags.is_empty();
    let scene = Scene::new(Task::Bottle, params)?;
    let judged: Vec<usize> = (0..scene.placements().len())
        .filter(|&c| scene.placements()[c].split != Split::Test)
        .collect();
    for chambers in grasping_sets() {
        let policy = grasp(&chambers, keep)?;
        let mut held = serde_json::Map::new();
        let mut min_pct = f64::INFINITY;
        for &c in &judged {
            let mut count = 0;
            for seed in 0..SEEDS {
                let (_, measures) = scene.rollout_measured(c, &policy, seed)?;
                if measures[&Measure::Success] > 0.5 {
                    count += 1;
                }
            }
            let pct = (100 * count) as f64 / SEEDS as f64;
            min_pct = min_pct.min(pct);
            held.insert(scene.placements()[c].name.clone(), json!(pct));
        }
        let names: Vec<&str> = chambers.iter().map(|&c| CHAMBER_NAMES[c]).collect();
        println!(
            "{}",
            json!({"chambers": names, "keep": keep, "held_pct": held, "min_pct": min_pct})
        );
    }
    Ok(())
}
