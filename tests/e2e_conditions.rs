//! The config's `conditions`: a run that lists a subset of the training placements trains a
//! controller at those only (log, summary, saved config), draws the samples a full run draws
//! there, is evaluated at every test placement, and keeps its list through `--resume`.

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The short config restricted to train_ccw (a top-level key comes before the tables).
fn subset_config() -> String {
    format!("conditions = [\"train_ccw\"]\n{SHORT_CONFIG}")
}

/// The uninterrupted two-iteration run at train_ccw only (made once, shared).
fn subset_run() -> &'static Path {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &RUN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let config = write_file(dir.path(), "subset.toml", &subset_config());
        let out = dir.path().join("run");
        train_valve(&out, &["--config", &config, "--iterations", "2"])
            .expect_success("run at train_ccw only");
        (dir, out)
    })
    .1
}

/// The (log time, body) of every message on `topic`.
fn messages_on(log: &[LogMessage], topic: &str) -> Vec<(u64, serde_json::Value)> {
    log.iter()
        .filter(|m| m.topic == topic)
        .map(|m| (m.log_time, m.body.clone()))
        .collect()
}

#[test]
fn print_config_lists_every_training_placement_by_default() {
    let out =
        gps_cli(["train", "--task", "valve", "--print-config"]).expect_success("print-config");
    assert!(
        out.stdout
            .contains("conditions = [\"train_cw\", \"train_ccw\", \"train_elsewhere\"]"),
        "{}",
        out.stdout
    );
}

#[test]
fn a_subset_trains_and_logs_only_its_conditions() {
    let run = subset_run();
    let log = read_log(&run.join("run.mcap"));
    let metrics = bodies(&log, "/metrics");
    assert_eq!(metrics.len(), 2, "one /metrics message per iteration");
    for m in &metrics {
        let names: Vec<&str> = m["conditions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["train_ccw"]);
    }
    for other in ["train_cw", "train_elsewhere"] {
        assert!(
            log.iter().all(|m| !m.topic.ends_with(other)),
            "no topic of {other}"
        );
    }
    assert!(!messages_on(&log, "/samples/train_ccw").is_empty());
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["conditions"], serde_json::json!(["train_ccw"]));
    for it in summary["iterations"].as_array().unwrap() {
        assert_eq!(it["mean_cost"].as_array().unwrap().len(), 1);
    }
    let saved = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(saved.contains("conditions = [\"train_ccw\"]"), "{saved}");
}

/// Seeds derive from the scene index of a condition, not its place in the list: train_ccw
/// alone draws the first iteration's samples the full run draws there.
#[test]
fn a_condition_alone_draws_the_samples_of_the_full_run() {
    let dir = tempfile::tempdir().unwrap();
    let short = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    let subset = write_file(dir.path(), "subset.toml", &subset_config());
    let (full, alone) = (dir.path().join("full"), dir.path().join("alone"));
    train_valve(&full, &["--config", &short, "--iterations", "1"]).expect_success("full run");
    train_valve(&alone, &["--config", &subset, "--iterations", "1"]).expect_success("subset");
    let full_log = read_log(&full.join("run.mcap"));
    let alone_log = read_log(&alone.join("run.mcap"));
    let want = messages_on(&full_log, "/samples/train_ccw");
    assert!(!want.is_empty());
    assert!(
        messages_on(&alone_log, "/samples/train_ccw") == want,
        "train_ccw's first samples differ from the full run's"
    );
}

#[test]
fn a_subset_policy_is_evaluated_at_every_test_placement() {
    let run = subset_run();
    let out = run.parent().unwrap().join("eval");
    let report = gps_cli([
        "eval",
        "--task",
        "valve",
        "--run",
        run.to_str().unwrap(),
        "--samples",
        "1",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ])
    .expect_success("eval of the subset run");
    let report: serde_json::Value = serde_json::from_str(&report.stdout).unwrap();
    let names: Vec<&str> = report["placements"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["test_a", "test_b", "test_c", "test_d"]);
}

#[test]
fn a_resumed_subset_run_keeps_its_list_and_another_list_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let subset = write_file(dir.path(), "subset.toml", &subset_config());
    let out = dir.path().join("run");
    let args = ["--config", &subset, "--iterations", "2"];
    train_valve(&out, &[&args[..], &["--stop-after", "1"]].concat()).expect_success("first half");
    let stopped = snapshot(&out);
    let other = write_file(
        dir.path(),
        "other.toml",
        &format!("conditions = [\"train_cw\"]\n{SHORT_CONFIG}"),
    );
    let default = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    for (what, config) in [("another list", &other), ("the default list", &default)] {
        train_valve(&out, &["--config", config, "--iterations", "2", "--resume"])
            .expect_error(what, &["config.toml", "differs"]);
        assert!(
            snapshot(&out) == stopped,
            "{what}: the run folder was changed"
        );
    }
    train_valve(&out, &[&args[..], &["--resume"]].concat()).expect_success("resumed run");
    let reference = subset_run();
    for file in [
        "policy.json",
        "config.toml",
        "checkpoints/iteration-0001.json",
        "checkpoints/iteration-0001.safetensors",
    ] {
        assert!(
            std::fs::read(out.join(file)).unwrap() == std::fs::read(reference.join(file)).unwrap(),
            "{file} differs from the uninterrupted run's"
        );
    }
}
