//! `gps-cli train --resume`: a run that is stopped (`--stop-after`) or killed and then resumed
//! ends with exactly the policy, checkpoints and log of an uninterrupted run (the log apart
//! from its wall-clock fields).

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const ITERATIONS: &str = "4";

/// The uninterrupted 4-iteration reference run (made once, shared by the tests).
fn reference_run() -> &'static Path {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &RUN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
        let out = dir.path().join("run");
        train_valve(&out, &["--config", &config, "--iterations", ITERATIONS])
            .expect_success("uninterrupted run");
        (dir, out)
    })
    .1
}

/// A message with its wall-clock fields removed (`wall_seconds` of /metrics).
fn without_wall_clock(m: &LogMessage) -> LogMessage {
    let mut m = m.clone();
    if m.topic == "/metrics" {
        let removed = m.body.as_object_mut().unwrap().remove("wall_seconds");
        assert!(removed.is_some(), "/metrics has wall_seconds");
    }
    m
}

/// Asserts that `run` ended exactly like the reference run; checkpoints are compared from
/// iteration `first_checkpoint` on (an extended run's earlier ones record the old
/// `iterations`).
fn assert_same_as_reference(run: &Path, first_checkpoint: usize) {
    let reference = reference_run();
    let policy = std::fs::read(run.join("policy.json")).unwrap();
    let want = std::fs::read(reference.join("policy.json")).unwrap();
    assert!(
        policy == want,
        "policy.json differs from the uninterrupted run's"
    );
    let checkpoints = snapshot(&run.join("checkpoints"));
    let want = snapshot(&reference.join("checkpoints"));
    assert_eq!(
        checkpoints.keys().collect::<Vec<_>>(),
        want.keys().collect::<Vec<_>>(),
        "checkpoint files"
    );
    for (name, bytes) in checkpoints.iter().skip(first_checkpoint) {
        assert!(
            bytes == &want[name],
            "checkpoint {} differs",
            name.display()
        );
    }
    assert_eq!(
        std::fs::read(run.join("config.toml")).unwrap(),
        std::fs::read(reference.join("config.toml")).unwrap()
    );
    let log = read_log(&run.join("run.mcap"));
    let want = read_log(&reference.join("run.mcap"));
    assert_eq!(log.len(), want.len(), "number of log messages");
    assert!(
        log.iter().filter(|m| m.topic == "/metrics").count() == 4,
        "one /metrics message per iteration"
    );
    for (i, (a, b)) in log.iter().zip(&want).enumerate() {
        assert_eq!(
            without_wall_clock(a),
            without_wall_clock(b),
            "log message {i} differs"
        );
    }
}

/// Rollouts, the conditions' dynamics fits and the network run on rayon's thread pool; each
/// draw has its own seed, so one thread gives the same run.
#[test]
fn single_threaded_run_equals_the_parallel_run() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    let out = dir.path().join("run");
    train_valve_with_env(
        &out,
        &["--config", &config, "--iterations", ITERATIONS],
        &[("RAYON_NUM_THREADS", "1")],
    )
    .expect_success("single-threaded run");
    assert_same_as_reference(&out, 0);
}

#[test]
fn stopped_then_resumed_run_equals_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    let out = dir.path().join("run");
    let args = ["--config", &config, "--iterations", ITERATIONS];
    train_valve(&out, &[&args[..], &["--stop-after", "2"]].concat()).expect_success("first half");
    let checkpoints = snapshot(&out.join("checkpoints"));
    assert_eq!(
        checkpoints
            .keys()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>(),
        ["iteration-0000.json", "iteration-0001.json"],
        "--stop-after 2 stops after two iterations"
    );
    train_valve(&out, &[&args[..], &["--resume"]].concat()).expect_success("resumed run");
    assert_same_as_reference(&out, 0);
}

#[test]
fn run_extended_by_resuming_with_more_iterations_equals_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    let out = dir.path().join("run");
    train_valve(&out, &["--config", &config, "--iterations", "2"]).expect_success("short run");
    train_valve(
        &out,
        &["--config", &config, "--iterations", "1", "--resume"],
    )
    .expect_error(
        "fewer iterations than completed",
        &["iterations", "completed 2"],
    );
    train_valve(
        &out,
        &["--config", &config, "--iterations", ITERATIONS, "--resume"],
    )
    .expect_success("extended run");
    assert_same_as_reference(&out, 2);
}

#[test]
fn killed_then_resumed_run_equals_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    let out = dir.path().join("run");
    let mut child = std::process::Command::new(BIN)
        .args(["train", "--task", "valve", "--quiet", "--config", &config])
        .args(["--iterations", ITERATIONS, "--out"])
        .arg(&out)
        .current_dir(project_root())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let first = out.join("checkpoints/iteration-0000.json");
    let started = Instant::now();
    while !first.exists() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("training ended ({status}) before its first checkpoint");
        }
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "no first checkpoint after 300 s"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !out.join("checkpoints/iteration-0003.json").exists(),
        "the run was killed before it finished"
    );
    assert!(
        !out.join("summary.json").exists(),
        "a killed run has no summary"
    );
    train_valve(
        &out,
        &["--config", &config, "--iterations", ITERATIONS, "--resume"],
    )
    .expect_success("resumed run");
    assert_same_as_reference(&out, 0);
}

#[test]
fn resume_with_a_different_config_is_refused() {
    let reference = reference_run();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    copy_tree(reference, &out);
    let before = snapshot(&out);
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    train_valve(
        &out,
        &[
            "--config",
            &config,
            "--iterations",
            ITERATIONS,
            "--seed",
            "2",
            "--resume",
        ],
    )
    .expect_error("resume with another seed", &["config.toml", "differs"]);
    assert!(snapshot(&out) == before, "the run folder is left as it was");
}
