//! `gps-cli train --resume`: a run that is stopped (`--stop-after`) or killed and then resumed
//! ends with exactly the policy, checkpoints and log of an uninterrupted run (the log apart
//! from its wall-clock fields). By default a run keeps only its newest checkpoint; with
//! `--keep-checkpoints`, every iteration's.

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const ITERATIONS: &str = "4";

/// The uninterrupted 4-iteration reference run, with every iteration's checkpoint (made
/// once, shared by the tests).
fn reference_run() -> &'static Path {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &RUN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
        let out = dir.path().join("run");
        train_valve(
            &out,
            &[
                "--config",
                &config,
                "--iterations",
                ITERATIONS,
                "--keep-checkpoints",
            ],
        )
        .expect_success("uninterrupted run");
        (dir, out)
    })
    .1
}

/// The names of the checkpoint files of `iterations` (the JSON and its tensors file).
fn checkpoint_files(iterations: &[usize]) -> Vec<String> {
    iterations
        .iter()
        .flat_map(|k| ["json", "safetensors"].map(|ext| format!("iteration-{k:04}.{ext}")))
        .collect()
}

/// The checkpoints a run keeps by default: only the newest, the final one.
const NEWEST: &[usize] = &[3];

/// A message with its wall-clock fields removed (`wall_seconds` of /metrics).
fn without_wall_clock(m: &LogMessage) -> LogMessage {
    let mut m = m.clone();
    if m.topic == "/metrics" {
        let removed = m.body.as_object_mut().unwrap().remove("wall_seconds");
        assert!(removed.is_some(), "/metrics has wall_seconds");
    }
    m
}

/// Asserts that `run` ended exactly like the reference run and holds the checkpoints of
/// `kept` iterations only, each byte for byte the reference run's.
fn assert_same_as_reference(run: &Path, kept: &[usize]) {
    assert_same_as(run, reference_run(), kept, 4);
}

/// Asserts that `run` ended exactly like `reference` (an uninterrupted run of `iterations`
/// iterations) and holds the checkpoints of `kept` iterations only, each byte for byte
/// `reference`'s.
fn assert_same_as(run: &Path, reference: &Path, kept: &[usize], iterations: usize) {
    let policy = std::fs::read(run.join("policy.json")).unwrap();
    let want = std::fs::read(reference.join("policy.json")).unwrap();
    assert!(
        policy == want,
        "policy.json differs from the uninterrupted run's"
    );
    let checkpoints = snapshot(&run.join("checkpoints"));
    let want = snapshot(&reference.join("checkpoints"));
    assert_eq!(
        checkpoints
            .keys()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>(),
        checkpoint_files(kept),
        "checkpoint files"
    );
    for (name, bytes) in &checkpoints {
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
        log.iter().filter(|m| m.topic == "/metrics").count() == iterations,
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
    assert_same_as_reference(&out, NEWEST);
}

/// With `--keep-checkpoints` on both invocations, every iteration's checkpoint stays.
#[test]
fn stopped_then_resumed_run_equals_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    let out = dir.path().join("run");
    let args = [
        "--config",
        &config,
        "--iterations",
        ITERATIONS,
        "--keep-checkpoints",
    ];
    train_valve(&out, &[&args[..], &["--stop-after", "2"]].concat()).expect_success("first half");
    let checkpoints = snapshot(&out.join("checkpoints"));
    assert_eq!(
        checkpoints
            .keys()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>(),
        checkpoint_files(&[0, 1]),
        "--stop-after 2 stops after two iterations"
    );
    train_valve(&out, &[&args[..], &["--resume"]].concat()).expect_success("resumed run");
    assert_same_as_reference(&out, &[0, 1, 2, 3]);
}

/// The folders a kill between two writes of an iteration leaves (the tensors file, then the
/// JSON, then the removal of the checkpoint before), each resumed without
/// `--keep-checkpoints`: the run ends as the uninterrupted one, with only its final
/// checkpoint.
#[test]
fn run_killed_between_the_writes_of_a_checkpoint_resumes_like_an_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    let stopped = dir.path().join("stopped");
    let args = ["--config", &config, "--iterations", ITERATIONS];
    train_valve(
        &stopped,
        &[&args[..], &["--stop-after", "2", "--keep-checkpoints"]].concat(),
    )
    .expect_success("first half");
    type Kill = fn(&Path);
    let kills: [(&str, Kill); 3] = [
        (
            "after the JSON, before removing the older checkpoint",
            |_| {},
        ),
        ("after the tensors file, before its JSON", |c| {
            std::fs::remove_file(c.join("iteration-0001.json")).unwrap();
        }),
        ("while writing the tensors file", |c| {
            std::fs::remove_file(c.join("iteration-0001.json")).unwrap();
            std::fs::remove_file(c.join("iteration-0001.safetensors")).unwrap();
            std::fs::write(c.join(".iteration-0001.safetensors.tmp"), b"half").unwrap();
        }),
    ];
    for (i, (when, kill)) in kills.into_iter().enumerate() {
        let out = dir.path().join(format!("run-{i}"));
        copy_tree(&stopped, &out);
        kill(&out.join("checkpoints"));
        train_valve(&out, &[&args[..], &["--resume"]].concat())
            .expect_success(&format!("resumed run killed {when}"));
        assert_same_as_reference(&out, NEWEST);
    }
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
    assert_same_as_reference(&out, NEWEST);
}

/// `kill -9` (SIGKILL) once a checkpoint's JSON has appeared, at the first iteration and at
/// the third, then `--resume`.
#[test]
fn killed_then_resumed_run_equals_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    for kill_after in [0, 2] {
        let out = dir.path().join(format!("run-{kill_after}"));
        kill_after_checkpoint(&out, &config, ITERATIONS, kill_after);
        train_valve(
            &out,
            &["--config", &config, "--iterations", ITERATIONS, "--resume"],
        )
        .expect_success(&format!("run killed after iteration {kill_after}, resumed"));
        assert_same_as_reference(&out, NEWEST);
    }
}

/// Starts `train --task valve --config CONFIG --iterations ITERATIONS --out OUT` and kills it
/// with SIGKILL once the checkpoint JSON of iteration `kill_after` has appeared, before the
/// run's last iteration.
fn kill_after_checkpoint(out: &Path, config: &str, iterations: &str, kill_after: usize) {
    let mut child = std::process::Command::new(BIN)
        .args(["train", "--task", "valve", "--quiet", "--config", config])
        .args(["--iterations", iterations, "--out"])
        .arg(out)
        .current_dir(project_root())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let checkpoint = out.join(format!("checkpoints/iteration-{kill_after:04}.json"));
    let started = Instant::now();
    while !checkpoint.exists() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("training ended ({status}) before {}", checkpoint.display());
        }
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "no {} after 300 s",
            checkpoint.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let last: usize = iterations.parse().unwrap();
    assert!(
        !out.join(format!("checkpoints/iteration-{:04}.json", last - 1))
            .exists(),
        "the run was killed before it finished"
    );
    assert!(
        !out.join("summary.json").exists(),
        "a killed run has no summary"
    );
}

/// MDGPS sampling the policy (`[algorithm] kind = "mdgps"`, `sample_on_policy = true`): a run
/// on one thread, and a run killed with SIGKILL after its first iteration and resumed, end
/// exactly as the uninterrupted parallel run.
#[test]
fn an_mdgps_run_single_threaded_or_killed_and_resumed_equals_the_uninterrupted_run() {
    const MDGPS: &str = "\n[algorithm]\nkind = \"mdgps\"\nsample_on_policy = true\n";
    const ITERATIONS: &str = "3";
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "mdgps.toml", &format!("{SHORT_CONFIG}{MDGPS}"));
    let args = ["--config", &config, "--iterations", ITERATIONS];
    let reference = dir.path().join("reference");
    train_valve(&reference, &args).expect_success("uninterrupted MDGPS run");
    let serial = dir.path().join("serial");
    train_valve_with_env(&serial, &args, &[("RAYON_NUM_THREADS", "1")])
        .expect_success("single-threaded MDGPS run");
    assert_same_as(&serial, &reference, &[2], 3);
    let killed = dir.path().join("killed");
    kill_after_checkpoint(&killed, &config, ITERATIONS, 0);
    train_valve(&killed, &[&args[..], &["--resume"]].concat()).expect_success("resumed MDGPS");
    assert_same_as(&killed, &reference, &[2], 3);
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

/// `[log]` changes what run.mcap keeps, never a number of the training: a run stopped after
/// two iterations and resumed with another `rollouts_every` trains as the uninterrupted run
/// (its policy, the state in its checkpoint's tensors, every log message but the rollout
/// topics), saves the new `[log]`, and keeps the rollouts of the remaining iterations by it.
/// With another seed as well, the resume is refused as any other difference is.
#[test]
fn a_run_resumed_with_another_log_setting_trains_as_the_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    let sparse = write_file(
        dir.path(),
        "sparse.toml",
        &format!("{SHORT_CONFIG}\n[log]\nrollouts_every = 3\n"),
    );
    let out = dir.path().join("run");
    let first = ["--config", &config, "--iterations", ITERATIONS];
    train_valve(&out, &[&first[..], &["--stop-after", "2"]].concat()).expect_success("first half");
    let before = snapshot(&out);
    let resume = ["--config", &sparse, "--iterations", ITERATIONS, "--resume"];
    train_valve(&out, &[&resume[..], &["--seed", "2"]].concat()).expect_error(
        "resume with another seed and [log]",
        &["config.toml", "differs"],
    );
    assert!(snapshot(&out) == before, "the run folder is left as it was");
    train_valve(&out, &resume).expect_success("resume with another [log]");

    let reference = reference_run();
    assert!(
        std::fs::read(out.join("policy.json")).unwrap()
            == std::fs::read(reference.join("policy.json")).unwrap(),
        "policy.json differs from the uninterrupted run's"
    );
    let tensors = "checkpoints/iteration-0003.safetensors";
    assert!(
        std::fs::read(out.join(tensors)).unwrap()
            == std::fs::read(reference.join(tensors)).unwrap(),
        "the final checkpoint's state differs from the uninterrupted run's"
    );
    let saved = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(saved.contains("[log]\nrollouts_every = 3\n"), "{saved}");

    let rollout_topic =
        |m: &LogMessage| m.topic.starts_with("/samples/") || m.topic.starts_with("/scene/");
    let log = read_log(&out.join("run.mcap"));
    let want = read_log(&reference.join("run.mcap"));
    let rest: Vec<LogMessage> = log
        .iter()
        .filter(|m| !rollout_topic(m))
        .map(without_wall_clock)
        .collect();
    let want_rest: Vec<LogMessage> = want
        .iter()
        .filter(|m| !rollout_topic(m))
        .map(without_wall_clock)
        .collect();
    assert!(
        rest == want_rest,
        "the log apart from the rollout topics differs"
    );
    // The reference keeps every iteration's rollouts; the resumed run those of iterations 0
    // and 1 (logged before the resume, every one), not 2 (2 mod 3 != 0), and 3 (the last).
    let rollouts = log.iter().filter(|m| rollout_topic(m)).count();
    let want_rollouts = want.iter().filter(|m| rollout_topic(m)).count();
    assert_eq!(
        rollouts * 4,
        want_rollouts * 3,
        "rollout messages of three iterations of four"
    );
    let iteration_2 = log
        .iter()
        .filter(|m| m.topic == "/metrics")
        .map(|m| m.log_time)
        .collect::<Vec<_>>();
    let (start, end) = (iteration_2[2], iteration_2[3]);
    assert!(
        !log.iter()
            .any(|m| rollout_topic(m) && (start..end).contains(&m.log_time)),
        "iteration 2 keeps no rollouts"
    );
}

/// A run folder of the previous version, stopped after two of four iterations: its log also
/// kept as per-iteration segments `log/iteration-NNNN.json.zst`, its `run.mcap` written after
/// the checkpoint (here one iteration behind, as a kill between the two left it) and its
/// checkpoint of format 4. It resumes and ends as the uninterrupted run, its log rebuilt
/// from the segments and `log/` removed.
#[test]
fn a_run_folder_of_the_previous_version_resumes_like_an_uninterrupted_run() {
    use sha2::Digest;
    let dir = tempfile::tempdir().unwrap();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    let out = dir.path().join("run");
    let args = ["--config", &config, "--iterations", ITERATIONS];
    train_valve(&out, &[&args[..], &["--stop-after", "2"]].concat()).expect_success("first half");
    let log = read_log(&out.join("run.mcap"));
    let starts: Vec<u64> = log
        .iter()
        .filter(|m| m.topic == "/metrics")
        .map(|m| m.log_time)
        .collect();
    assert_eq!(starts.len(), 2, "two iterations logged");
    // The segments, as the previous version wrote them (LogRecord JSON, zstd).
    std::fs::create_dir_all(out.join("log")).unwrap();
    for k in 0..2 {
        let records: Vec<serde_json::Value> = log
            .iter()
            .filter(|m| m.log_time >= starts[k] && (k == 1 || m.log_time < starts[1]))
            .map(|m| {
                let schema = match m.schema_name.as_str() {
                    "gps.IterationMetrics" => "Metrics",
                    "gps.CorrespondenceWeights" => "Correspondence",
                    "gps.SampleTrajectory" => "SampleTrajectory",
                    "foxglove.SceneUpdate" => "SceneUpdate",
                    "foxglove.Log" => "Log",
                    other => panic!("schema {other}"),
                };
                serde_json::json!({"topic": m.topic, "schema": schema,
                    "log_time_ns": m.log_time, "message": m.body})
            })
            .collect();
        let json = serde_json::to_vec(&records).unwrap();
        let path = out.join(format!("log/iteration-{k:04}.json.zst"));
        std::fs::write(path, zstd::encode_all(&json[..], 3).unwrap()).unwrap();
    }
    // run.mcap with iteration 0 only.
    {
        let file = std::fs::File::create(out.join("run.mcap")).unwrap();
        let mut writer = mcap::Writer::new(std::io::BufWriter::new(file)).unwrap();
        let mut channels = std::collections::BTreeMap::new();
        for m in log.iter().filter(|m| m.log_time < starts[1]) {
            let channel = *channels.entry(m.topic.clone()).or_insert_with(|| {
                let schema = writer
                    .add_schema(&m.schema_name, "jsonschema", b"{}")
                    .unwrap();
                writer
                    .add_channel(schema, &m.topic, "json", &Default::default())
                    .unwrap()
            });
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            };
            let data = serde_json::to_vec(&m.body).unwrap();
            writer.write_to_known_channel(&header, &data).unwrap();
        }
        writer.finish().unwrap();
    }
    // A format-4 checkpoint (its checksum made to match).
    let path = out.join("checkpoints/iteration-0001.json");
    let mut doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let map = doc.as_object_mut().unwrap();
    let mut integrity = map.remove("integrity").unwrap();
    map.insert("format_version".into(), serde_json::json!(4));
    let compact = serde_json::to_vec(&doc).unwrap();
    let sha: String = sha2::Sha256::digest(&compact)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    integrity["json_sha256"] = serde_json::json!(sha);
    doc.as_object_mut()
        .unwrap()
        .insert("integrity".into(), integrity);
    std::fs::write(&path, serde_json::to_vec_pretty(&doc).unwrap()).unwrap();

    train_valve(&out, &[&args[..], &["--resume"]].concat())
        .expect_success("resumed run of the previous version");
    assert!(!out.join("log").exists(), "the segments were removed");
    assert_same_as_reference(&out, NEWEST);
}
