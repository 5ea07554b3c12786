//! `controller.smooth_noise_sigma`: the controllers' training samples explore with noise
//! filtered over time. Read from the actions of the first iteration's samples on the valve,
//! whose initial controllers are u_t = √v ε_t (zero gains, zero mean, variance v = 0.03), so
//! the actions are the exploration noise itself. With the key at 0 the run is unchanged.

mod common;

use common::*;
use std::path::{Path, PathBuf};

/// The valve preset's `controller.initial_variance`.
const VALVE_INITIAL_VARIANCE: f64 = 0.03;

/// A one-iteration valve run with SHORT_CONFIG and `controller` as its `[controller]` table.
fn short_run(dir: &Path, name: &str, controller: &str) -> PathBuf {
    let text = format!("{SHORT_CONFIG}\n[controller]\n{controller}");
    let config = write_file(dir, &format!("{name}.toml"), &text);
    let out = dir.join(name);
    train_valve(&out, &["--config", &config, "--iterations", "1"]).expect_success(name);
    out
}

/// The action sequences [T][dU] of every sample of iteration 0, over all conditions.
fn first_iteration_actions(run: &Path) -> Vec<Vec<Vec<f64>>> {
    let log = read_log(&run.join("run.mcap"));
    let mut sequences: std::collections::BTreeMap<(String, u64), Vec<Vec<f64>>> =
        Default::default();
    for m in log.iter().filter(|m| m.topic.starts_with("/samples/")) {
        if m.body["iteration"].as_u64() != Some(0) {
            continue;
        }
        let key = (
            m.body["condition"].as_str().unwrap().to_string(),
            m.body["sample"].as_u64().unwrap(),
        );
        let action: Vec<f64> = m.body["action"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        sequences.entry(key).or_default().push(action);
    }
    assert!(!sequences.is_empty(), "no samples in {}", run.display());
    sequences.into_values().collect()
}

/// Population variance and lag-1 autocorrelation of one action dimension over an episode.
fn variance_and_lag1(actions: &[Vec<f64>], i: usize) -> (f64, f64) {
    let x: Vec<f64> = actions.iter().map(|a| a[i]).collect();
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let d: Vec<f64> = x.iter().map(|v| v - mean).collect();
    let ss: f64 = d.iter().map(|v| v * v).sum();
    let lag1: f64 = d.windows(2).map(|w| w[0] * w[1]).sum();
    (ss / x.len() as f64, lag1 / ss)
}

/// The mean lag-1 autocorrelation over every sample and dimension, and the largest relative
/// deviation of a dimension's episode variance from the controller's variance.
fn noise_statistics(run: &Path) -> (f64, f64) {
    let (mut lag1_sum, mut count, mut worst_variance) = (0.0, 0.0, 0.0_f64);
    for actions in first_iteration_actions(run) {
        for i in 0..actions[0].len() {
            let (variance, lag1) = variance_and_lag1(&actions, i);
            lag1_sum += lag1;
            count += 1.0;
            let deviation = (variance / VALVE_INITIAL_VARIANCE - 1.0).abs();
            worst_variance = worst_variance.max(deviation);
        }
    }
    (lag1_sum / count, worst_variance)
}

#[test]
fn smoothed_noise_reaches_the_samples_and_zero_sigma_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let preset = short_run(dir.path(), "preset", "");
    let off = short_run(
        dir.path(),
        "off",
        "smooth_noise_sigma = 0.0\nsmooth_noise_renormalize = false\n",
    );
    let smooth = short_run(dir.path(), "smooth", "smooth_noise_sigma = 2.0\n");

    let policy = |run: &Path| std::fs::read(run.join("policy.json")).unwrap();
    assert!(
        policy(&off) == policy(&preset),
        "σ = 0 must leave the run as it is without the key"
    );
    assert!(policy(&smooth) != policy(&preset));

    let (white_lag1, _) = noise_statistics(&preset);
    let (smooth_lag1, smooth_variance) = noise_statistics(&smooth);
    eprintln!("lag-1 autocorrelation: per-step noise {white_lag1:.3}, σ = 2 {smooth_lag1:.3}");
    assert!(white_lag1.abs() < 0.2, "{white_lag1}");
    assert!(smooth_lag1 > 0.6, "{smooth_lag1}");
    // Renormalised (the default): each chamber's noise has unit variance over the episode,
    // so its action has the controller's variance exactly, up to the log's precision: the
    // `/samples` topic carries actions as f32 (relative rounding 2^-24 ≈ 6e-8 per value), so
    // the variance read back deviates by up to a few 1e-7 (without renormalisation by ~0.1).
    assert!(smooth_variance < 1e-6, "{smooth_variance}");
}

#[test]
fn print_config_shows_the_smoothing_keys() {
    let run = gps_cli(["train", "--task", "bottle", "--print-config"]).expect_success("print");
    assert!(
        run.stdout.contains("smooth_noise_sigma = "),
        "{}",
        run.stdout
    );
    assert!(
        run.stdout.contains("smooth_noise_renormalize = true"),
        "{}",
        run.stdout
    );
}
