//! The hand-designed baselines' outcomes under a physics setting: every named open-loop
//! sequence of every task at every condition, 5 seeded rollouts each, one JSON line per
//! (task, sequence, condition) with the mean of each success measure, and at the end one
//! line with the wall time. For judging a change of the physics step or solver iterations
//! by what it does to the tasks (compare the lines of two settings).
//!
//! `cargo run --release -p hand-sim --example baseline_outcomes -- [--dt S] [--iterations N]`
//! (defaults: `HandParams::default()`).

use std::time::Instant;

use hand_sim::scripted::Sequence;
use hand_sim::{Scene, Task};
use serde_json::json;

#[path = "common/physics_args.rs"]
mod physics_args;
use physics_args::params_from_args;

const SEEDS: u64 = 5;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let params = params_from_args()?;
    let start = Instant::now();
    for task in Task::ALL {
        let scene = Scene::new(task, params.clone())?;
        for sequence in Sequence::of_task(task) {
            let policy = sequence.policy()?;
            for (c, placement) in scene.placements().iter().enumerate() {
                let mut sums = hand_sim::Measures::new();
                for seed in 0..SEEDS {
                    let (_, measures) = scene.rollout_measured(c, &policy, seed)?;
                    for (name, value) in measures {
                        *sums.entry(name).or_default() += value / SEEDS as f64;
                    }
                }
                println!(
                    "{}",
                    json!({
                        "task": task.name(),
                        "sequence": sequence.name(),
                        "condition": placement.name,
                        "mean": sums,
                    })
                );
            }
        }
    }
    println!(
        "{}",
        json!({
            "physics_dt_s": params.physics_dt_s,
            "solver_iterations": params.solver_iterations,
            "wall_seconds": start.elapsed().as_secs_f64(),
        })
    );
    Ok(())
}
