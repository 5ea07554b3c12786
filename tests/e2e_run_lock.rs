//! One process per run folder: while a `train` writes a folder, a second `train` into it
//! (fresh, `--force` or `--resume`) fails at once, naming the folder and the other process, and
//! the first run finishes untouched. A run trained again with `--force` keeps nothing of the
//! previous run's evaluation.

mod common;

use common::*;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const ITERATIONS: &str = "4";

fn spawn_training(config: &str, out: &Path) -> Child {
    Command::new(BIN)
        .args(["train", "--task", "valve", "--quiet", "--config", config])
        .args(["--iterations", ITERATIONS, "--out"])
        .arg(out)
        .current_dir(project_root())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits until the run in `out` holds its lock and has written its config.
fn wait_until_running(out: &Path, child: &mut Child) {
    let started = Instant::now();
    let lock = out.join(".lock");
    while !(out.join("config.toml").exists()
        && std::fs::read_to_string(&lock).is_ok_and(|t| t.contains("pid")))
    {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("training ended ({status}) before it started writing");
        }
        assert!(started.elapsed() < Duration::from_secs(120), "not started");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn a_second_training_into_a_folder_in_use_fails_and_the_first_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    let out = dir.path().join("run");
    let mut first = spawn_training(&config, &out);
    wait_until_running(&out, &mut first);
    let folder = out.display().to_string();
    let holder = format!("pid {}", first.id());
    for extra in [&[][..], &["--force"], &["--resume"]] {
        let args = [
            &["--config", config.as_str(), "--iterations", "1"][..],
            extra,
        ]
        .concat();
        let started = Instant::now();
        train_valve(&out, &args).expect_error(
            &format!("a second train {extra:?} into a folder in use"),
            &[&folder, &holder, "is writing this run folder"],
        );
        assert!(
            first.try_wait().unwrap().is_none(),
            "the first run is still going after the second one failed ({:?})",
            started.elapsed()
        );
    }
    let status = first.wait_with_output().unwrap();
    assert!(
        status.status.success(),
        "the first run failed: {}",
        String::from_utf8_lossy(&status.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["completed_iterations"], 4, "{summary}");
    let saved = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(saved.contains("iterations = 4"), "{saved}");
    // By default only the newest checkpoint stays.
    for k in 0..4 {
        for ext in ["json", "safetensors"] {
            let path = out.join(format!("checkpoints/iteration-{k:04}.{ext}"));
            assert_eq!(path.exists(), k == 3, "{}", path.display());
        }
    }

    // The folder is free once the first run has ended; --force then clears its evaluation.
    std::fs::create_dir_all(out.join("eval")).unwrap();
    std::fs::write(out.join("eval/report.json"), "{}").unwrap();
    train_valve(&out, &["--config", &config, "--iterations", "1", "--force"])
        .expect_success("train --force after the first run ended");
    assert!(
        !out.join("eval").exists(),
        "--force removed the earlier run's eval/"
    );
    assert!(!out.join("checkpoints/iteration-0001.json").exists());
}

#[test]
fn a_folder_holding_only_a_released_lock_counts_as_empty() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    let out = dir.path().join("run");
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join(".lock"), "pid 1: an earlier, finished run").unwrap();
    train_valve(&out, &["--config", &config, "--iterations", "1"])
        .expect_success("a fresh run into a folder with a stale lock file");
}
