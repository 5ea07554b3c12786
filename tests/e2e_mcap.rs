//! The run log is valid MCAP for an independent reader: tests/check_mcap.py reads run.mcap
//! with the PyPI `mcap` package and validates every message against its JSON Schema
//! (`jsonschema`), both installed in .venv by scripts/setup.sh, and the foxglove.* messages
//! also against Foxglove's own published JSON Schemas (npm `@foxglove/schemas`, which
//! scripts/setup.sh writes to tests/foxglove/jsonschema).

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

const ITERATIONS: usize = 2;

fn python() -> PathBuf {
    let python = project_root().join(".venv/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run `bash scripts/setup.sh` first",
        python.display()
    );
    python
}

/// Foxglove's published JSON Schemas, one file per schema (scripts/setup.sh writes them).
fn foxglove_schemas() -> PathBuf {
    let dir = project_root().join("tests/foxglove/jsonschema");
    assert!(
        dir.join("VERSION").exists() && dir.join("foxglove.SceneUpdate.json").exists(),
        "Foxglove's JSON Schemas are missing from {}: run `bash scripts/setup.sh` first \
         (it installs the npm package @foxglove/schemas pinned by tests/foxglove/package-lock.json)",
        dir.display()
    );
    dir
}

/// Runs the checker on `mcap` for the valve's training conditions, with Foxglove's schemas.
fn check_mcap(mcap: &Path) -> Run {
    let output = Command::new(python())
        .arg(project_root().join("tests/check_mcap.py"))
        .arg(mcap)
        .args(["--conditions", &VALVE_TRAIN.join(",")])
        .args(["--iterations", &ITERATIONS.to_string()])
        .arg("--foxglove-schemas")
        .arg(foxglove_schemas())
        .output()
        .expect("python runs");
    Run {
        status: output.status,
        stdout: String::from_utf8_lossy(&output.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
    }
}

/// A short valve run's folder.
fn run() -> &'static Path {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &RUN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
        let out = dir.path().join("run");
        train_valve(
            &out,
            &["--config", &config, "--iterations", &ITERATIONS.to_string()],
        )
        .expect_success("training");
        (dir, out)
    })
    .1
}

#[test]
fn independent_reader_accepts_the_run_log() {
    let result = check_mcap(&run().join("run.mcap")).expect_success("check_mcap.py");
    let report: serde_json::Value = serde_json::from_str(result.stdout.trim()).unwrap();
    let counts = report["messages"].as_object().unwrap();
    eprintln!("message counts: {counts:?}");
    assert_eq!(counts["/metrics"], ITERATIONS);
    assert_eq!(counts["/log"], ITERATIONS);
    for c in VALVE_TRAIN {
        assert_eq!(counts[&format!("/correspondence/{c}")], ITERATIONS);
        // Every sample's every step: 3 samples per condition (SHORT_CONFIG).
        let samples = counts[&format!("/samples/{c}")].as_u64().unwrap();
        assert!(
            samples > 0 && samples % (3 * ITERATIONS as u64) == 0,
            "{samples} sample messages"
        );
        assert!(counts[&format!("/scene/{c}")].as_u64().unwrap() >= ITERATIONS as u64);
    }
    // The foxglove.* channels were also held to Foxglove's own schemas.
    let foxglove = &report["foxglove_schemas"];
    let pinned = std::fs::read_to_string(foxglove_schemas().join("VERSION")).unwrap();
    assert_eq!(foxglove["version"], pinned.trim());
    let mut want: Vec<String> = VALVE_TRAIN.iter().map(|c| format!("/scene/{c}")).collect();
    want.push("/log".into());
    want.sort();
    assert_eq!(foxglove["topics"], serde_json::json!(want));
}

#[test]
fn independent_reader_rejects_a_truncated_log() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(run().join("run.mcap")).unwrap();
    let path = dir.path().join("truncated.mcap");
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let result = check_mcap(&path);
    assert!(
        !result.status.success(),
        "a truncated file passes: {}",
        result.stdout
    );
    assert!(
        result.stderr.contains("truncated.mcap"),
        "{}",
        result.stderr
    );
}

/// The checker itself fails on a message that does not match its schema, on a wrong schema
/// name and on a missing channel (so its success above means something).
#[test]
fn independent_reader_rejects_schema_violations() {
    let dir = tempfile::tempdir().unwrap();
    let log = read_log(&run().join("run.mcap"));
    let schema_text = |name: &str| {
        std::fs::read(project_root().join(format!("crates/gps-cli/schemas/{name}.json"))).unwrap()
    };
    // Rewrites the run's log with `edit` applied to each message (None drops it).
    let rewrite = |file: &str, edit: &dyn Fn(&LogMessage) -> Option<LogMessage>| -> PathBuf {
        let path = dir.path().join(file);
        let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let mut writer = mcap::Writer::new(file).unwrap();
        let mut channels = std::collections::BTreeMap::new();
        for m in log.iter().filter_map(edit) {
            let channel = *channels.entry(m.topic.clone()).or_insert_with(|| {
                let schema = writer
                    .add_schema(
                        &m.schema_name,
                        "jsonschema",
                        &schema_text(match m.topic.as_str() {
                            "/metrics" => "gps.IterationMetrics",
                            "/log" => "foxglove.Log",
                            t if t.starts_with("/correspondence/") => "gps.CorrespondenceWeights",
                            t if t.starts_with("/samples/") => "gps.SampleTrajectory",
                            _ => "foxglove.SceneUpdate",
                        }),
                    )
                    .unwrap();
                writer
                    .add_channel(schema, &m.topic, "json", &Default::default())
                    .unwrap()
            });
            writer
                .write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: channel,
                        sequence: m.sequence,
                        log_time: m.log_time,
                        publish_time: m.publish_time,
                    },
                    &serde_json::to_vec(&m.body).unwrap(),
                )
                .unwrap();
        }
        writer.finish().unwrap();
        path
    };
    // Unchanged, the rewritten log passes (the rewriting itself is faithful).
    let same = rewrite("same.mcap", &|m| Some(m.clone()));
    check_mcap(&same).expect_success("rewritten log");

    let bad_type = rewrite("bad_type.mcap", &|m| {
        let mut m = m.clone();
        if m.topic == "/metrics" && m.sequence == 1 {
            m.body["iteration"] = serde_json::json!("one");
        }
        Some(m)
    });
    let r = check_mcap(&bad_type);
    assert!(!r.status.success());
    assert!(
        r.stderr.contains("/metrics message 1") && r.stderr.contains("schema"),
        "{}",
        r.stderr
    );

    let renamed = rewrite("renamed.mcap", &|m| {
        let mut m = m.clone();
        if m.topic == "/log" {
            m.schema_name = "gps.Log".into();
        }
        Some(m)
    });
    let r = check_mcap(&renamed);
    assert!(!r.status.success());
    assert!(r.stderr.contains("foxglove.Log"), "{}", r.stderr);

    // A SceneUpdate deletion without its `type` and `timestamp`: the log's own schema (the
    // subset of foxglove.SceneUpdate that gps-cli writes) accepts any deletion object, while
    // Foxglove's published schema requires both, so only the second check catches it.
    let bad_deletion = rewrite("bad_deletion.mcap", &|m| {
        let mut m = m.clone();
        if m.topic == "/scene/train_cw" && m.sequence == 1 {
            m.body["deletions"] = serde_json::json!([{"id": "train_cw"}]);
        }
        Some(m)
    });
    let r = check_mcap(&bad_deletion);
    assert!(!r.status.success(), "{}", r.stdout);
    assert!(
        r.stderr.contains("/scene/train_cw message 1")
            && r.stderr.contains("Foxglove's published schema")
            && r.stderr.contains("deletions"),
        "{}",
        r.stderr
    );

    let missing = rewrite("missing.mcap", &|m| {
        (m.topic != "/scene/train_ccw").then(|| m.clone())
    });
    let r = check_mcap(&missing);
    assert!(!r.status.success());
    assert!(r.stderr.contains("/scene/train_ccw"), "{}", r.stderr);
}
