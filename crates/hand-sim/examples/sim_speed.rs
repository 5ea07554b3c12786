//! Simulation speed: random-action rollouts of every scene on one thread, one JSON line per
//! scene: {"scene", "sim_seconds", "wall_seconds", "realtime_factor", "cpu_seconds",
//! "realtime_factor_cpu"}. `cpu_seconds` is the time the thread ran on a CPU (Linux's
//! schedstat; null elsewhere): on a shared, loaded machine the wall time also counts the
//! time the thread waited for a core, and `realtime_factor_cpu = sim_seconds / cpu_seconds`
//! is the steadier figure.
//!
//! Run with `cargo run --release -p hand-sim --example sim_speed [-- --dt S --iterations N]`;
//! the overrides of the physics step and solver iterations are for measuring a candidate
//! physics setting (defaults: `HandParams::default()`).

use std::time::Instant;

use hand_sim::{Scene, Task};
use lfd_core::{Environment, Policy};

#[path = "common/physics_args.rs"]
mod physics_args;
use physics_args::params_from_args;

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

/// CPU time the calling thread has run so far (s): the first field of
/// `/proc/thread-self/schedstat`, in nanoseconds. None where there is no such file.
fn thread_cpu_seconds() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let params = params_from_args()?;
    let rollouts_per_condition = 2;
    for task in Task::ALL {
        let scene = Scene::new(task, params.clone())?;
        let mut sim_seconds = 0.0;
        let cpu_start = thread_cpu_seconds();
        let start = Instant::now();
        for c in 0..scene.conditions().len() {
            for seed in 0..rollouts_per_condition {
                scene.rollout(c, &RandomActions, seed)?;
                sim_seconds += scene.horizon() as f64 / scene.control_rate_hz();
            }
        }
        let wall_seconds = start.elapsed().as_secs_f64();
        let cpu_seconds = cpu_start.zip(thread_cpu_seconds()).map(|(a, b)| b - a);
        println!(
            "{}",
            serde_json::json!({
                "scene": task.name(),
                "sim_seconds": sim_seconds,
                "wall_seconds": wall_seconds,
                "realtime_factor": sim_seconds / wall_seconds,
                "cpu_seconds": cpu_seconds,
                "realtime_factor_cpu": cpu_seconds.map(|c| sim_seconds / c),
            })
        );
    }
    Ok(())
}
