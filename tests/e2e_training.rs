//! What training must achieve on the valve task with its shipped preset (seed 1): the LfD
//! cost falls, and each controller's correspondence weight ends concentrated on a
//! demonstration achievable from its placement. Both are read from the run's log.

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The valve run with the shipped preset, as a user runs it (made once, shared).
fn preset_run() -> &'static Path {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &RUN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run");
        // Every iteration's checkpoint, for the priors' histories.
        train_valve(&out, &["--keep-checkpoints"]).expect_success("training the valve preset");
        (dir, out)
    })
    .1
}

/// Mean LfD cost per condition name, per iteration, from /metrics.
fn costs(log: &[LogMessage]) -> Vec<Vec<(String, f64)>> {
    bodies(log, "/metrics")
        .iter()
        .map(|m| {
            m["conditions"]
                .as_array()
                .unwrap()
                .iter()
                .map(|c| {
                    (
                        c["name"].as_str().unwrap().to_string(),
                        c["mean_cost"].as_f64().unwrap(),
                    )
                })
                .collect()
        })
        .collect()
}

#[test]
fn mean_lfd_cost_falls_on_every_condition() {
    let run = preset_run();
    let log = read_log(&run.join("run.mcap"));
    let per_iteration = costs(&log);
    assert!(per_iteration.len() >= 2, "at least two iterations");
    for (k, row) in per_iteration.iter().enumerate() {
        eprintln!("iteration {}: {row:?}", k + 1);
    }
    // summary.json reports the same costs as the log.
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("summary.json")).unwrap()).unwrap();
    let summary_costs: Vec<Vec<f64>> = summary["iterations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|it| serde_json::from_value(it["mean_cost"].clone()).unwrap())
        .collect();
    let log_costs: Vec<Vec<f64>> = per_iteration
        .iter()
        .map(|row| row.iter().map(|(_, c)| *c).collect())
        .collect();
    assert_eq!(summary_costs, log_costs, "summary.json and run.mcap costs");
    let first = &per_iteration[0];
    let last = per_iteration.last().unwrap();
    let names: Vec<&str> = first.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, VALVE_TRAIN);
    let rising: Vec<String> = first
        .iter()
        .zip(last)
        // Not below the first (a NaN cost counts as not below).
        .filter(|((_, a), (_, b))| b.partial_cmp(a) != Some(std::cmp::Ordering::Less))
        .map(|((n, a), (_, b))| format!("{n}: first {a:.1}, last {b:.1}"))
        .collect();
    assert!(
        rising.is_empty(),
        "the mean LfD cost did not fall over {} iterations on: {}",
        per_iteration.len(),
        rising.join("; ")
    );
}

#[test]
fn correspondence_weights_concentrate_on_an_achievable_demonstration() {
    let run = preset_run();
    let log = read_log(&run.join("run.mcap"));
    // The demonstration achievable from each training placement (hand-sim's scene).
    let achievable = [
        ("train_cw", "clockwise"),
        ("train_ccw", "anticlockwise"),
        ("train_elsewhere", "anticlockwise_elsewhere"),
    ];
    let iterations = bodies(&log, "/metrics").len();
    let mut failures = Vec::new();
    for (condition, demo) in achievable {
        let messages = bodies(&log, &format!("/correspondence/{condition}"));
        assert_eq!(messages.len(), iterations, "one message per iteration");
        let last = messages.last().unwrap();
        assert_eq!(last["iteration"], iterations - 1);
        let demos: Vec<&str> = last["demos"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d.as_str().unwrap())
            .collect();
        let mean: Vec<f64> = serde_json::from_value(last["mean_weights"].clone()).unwrap();
        let weights: Vec<Vec<f64>> = serde_json::from_value(last["weights"].clone()).unwrap();
        // mean_weights is the time average of the per-step weights, which sum to one.
        for row in &weights {
            assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-9, "{row:?}");
        }
        for (j, m) in mean.iter().enumerate() {
            let avg = weights.iter().map(|r| r[j]).sum::<f64>() / weights.len() as f64;
            assert!((avg - m).abs() < 1e-9);
        }
        let j = demos.iter().position(|d| *d == demo).unwrap();
        eprintln!("{condition}: mean weights {demos:?} = {mean:.3?}");
        if mean[j] < 0.8 {
            failures.push(format!("{condition} -> {demo}: {:.3}", mean[j]));
        }
    }
    assert!(
        failures.is_empty(),
        "weight below 0.8 on the achievable demonstration: {}",
        failures.join("; ")
    );
}

/// Each condition's dynamics prior from the checkpoint after iteration `k`: the number of
/// trajectories in its history and its bound `max_samples`; and the samples per condition.
fn prior_histories(run: &Path, k: usize) -> (Vec<(usize, usize)>, usize) {
    let path = run.join(format!("checkpoints/iteration-{k:04}.json"));
    let text = std::fs::read_to_string(&path).expect("checkpoint");
    let state: serde_json::Value = serde_json::from_str(&text).unwrap();
    let count = |v: &serde_json::Value| v.as_u64().unwrap() as usize;
    let priors = state["conditions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let prior = &c["dynamics_prior"];
            (
                count(&prior["history"]["count"]),
                count(&prior["config"]["max_samples"]),
            )
        })
        .collect();
    let max_trajectories = count(&state["config"]["dynamics"]["max_trajectories"]);
    for &(_, bound) in &priors {
        assert_eq!(
            bound, max_trajectories,
            "each prior's bound is the config's"
        );
    }
    (priors, count(&state["config"]["samples"]["per_condition"]))
}

#[test]
fn each_conditions_dynamics_prior_holds_its_samples_of_this_and_earlier_iterations() {
    let run = preset_run();
    let (first, per_condition) = prior_histories(run, 0);
    assert_eq!(first.len(), 3, "one prior per training condition");
    assert!(first.iter().all(|&(n, _)| n == per_condition), "{first:?}");
    // After the second iteration: the first one's samples stay, up to the reference's
    // bound of max_samples - 1 trajectories.
    let (second, _) = prior_histories(run, 1);
    assert!(
        second
            .iter()
            .all(|&(n, bound)| n == (2 * per_condition).min(bound - 1)),
        "{second:?}"
    );
}

/// `controller_mean_measures` in /metrics is a rollout of each controller without its
/// noise. The initial controllers have zero mean, and a zero command opens no valve, so
/// without noise the lever stays centred, where their noisy samples turn it.
#[test]
fn noise_free_controller_rollouts_show_what_the_controllers_do_without_noise() {
    let run = preset_run();
    let log = read_log(&run.join("run.mcap"));
    let metrics = bodies(&log, "/metrics");
    for m in &metrics {
        for c in m["conditions"].as_array().unwrap() {
            let r = c["controller_mean_measures"]["rotation_deg"].as_f64();
            assert!(r.is_some_and(f64::is_finite), "{c}");
        }
    }
    let first = metrics[0]["conditions"].as_array().unwrap();
    let mut noisy_turn = 0.0_f64;
    for c in first {
        let still = c["controller_mean_measures"]["rotation_deg"]
            .as_f64()
            .unwrap();
        let noisy = c["measures"]["rotation_deg"].as_f64().unwrap();
        eprintln!("{}: noise-free {still:.2}°, samples {noisy:.2}°", c["name"]);
        assert!(still.abs() < 1.0, "{}: {still}° without noise", c["name"]);
        noisy_turn = noisy_turn.max(noisy.abs());
    }
    assert!(
        noisy_turn > 10.0,
        "the noisy samples turn the lever: {noisy_turn}°"
    );
}
