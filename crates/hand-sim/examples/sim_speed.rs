//! Simulation speed: random-action rollouts of every scene on one thread, one JSON line per
//! scene: {"scene", "sim_seconds", "wall_seconds", "realtime_factor"}.
//!
//! Run with `cargo run --release -p hand-sim --example sim_speed`.

use std::time::Instant;

use hand_sim::{HandParams, Scene, Task};
use lfd_core::{Environment, Policy};

/// Actions u_t = 2 n_t from the environment's standard-normal noise: valves opening and
/// closing at random.
struct RandomActions;

impl Policy for RandomActions {
    fn act(&self, _t: usize, _state: &[f64], noise: &[f64], action: &mut [f64]) {
        for (a, n) in action.iter_mut().zip(noise) {
            *a = 2.0 * n;
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rollouts_per_condition = 2;
    for task in Task::ALL {
        let scene = Scene::new(task, HandParams::default())?;
        let mut sim_seconds = 0.0;
        let start = Instant::now();
        for c in 0..scene.conditions().len() {
            for seed in 0..rollouts_per_condition {
                scene.rollout(c, &RandomActions, seed)?;
                sim_seconds += scene.horizon() as f64 / scene.control_rate_hz();
            }
        }
        let wall_seconds = start.elapsed().as_secs_f64();
        println!(
            "{}",
            serde_json::json!({
                "scene": task.name(),
                "sim_seconds": sim_seconds,
                "wall_seconds": wall_seconds,
                "realtime_factor": sim_seconds / wall_seconds,
            })
        );
    }
    Ok(())
}
