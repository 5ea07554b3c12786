//! Bad input to `gps-cli train`: each case ends with a clear message naming the file or key,
//! exit status 1, no panic, and the earlier outputs in the output folder left byte for byte as
//! they were (the cases that could overwrite a run are run with `--force` on an existing run).

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A short valve run stopped after its first of two iterations (made once, shared; each test
/// works on its own copy).
fn base_run() -> &'static Path {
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
                "2",
                "--stop-after",
                "1",
            ],
        )
        .expect_success("base run");
        (dir, out)
    })
    .1
}

/// A copy of the base run in a new temporary folder, with that folder.
fn copy_of_base_run() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    copy_tree(base_run(), &out);
    (dir, out)
}

/// Runs `train --force --config <text>` over a copy of the base run; asserts the failure
/// names every one of `needles` and the run folder is unchanged.
fn assert_config_rejected(what: &str, config_text: &str, needles: &[&str]) -> String {
    let (dir, out) = copy_of_base_run();
    let before = snapshot(&out);
    let config = write_file(dir.path(), "user.toml", config_text);
    let message = train_valve(&out, &["--config", &config, "--force"])
        .expect_error(what, &[&["user.toml"][..], needles].concat());
    assert!(
        snapshot(&out) == before,
        "{what}: the earlier run was changed"
    );
    message
}

/// A `[demos]` table with these files and the preset's selection settings.
fn demos_table(files: &[&str]) -> String {
    let quoted: Vec<String> = files.iter().map(|f| format!("{f:?}")).collect();
    format!("[demos]\nfiles = [{}]\n", quoted.join(", "))
}

/// Runs `train --force` with `files` as the demonstrations over a copy of the base run.
fn assert_demos_rejected(what: &str, files: &[&str], needles: &[&str]) {
    let (dir, out) = copy_of_base_run();
    let before = snapshot(&out);
    let config = write_file(
        dir.path(),
        "user.toml",
        &format!("{SHORT_CONFIG}\n{}", demos_table(files)),
    );
    train_valve(&out, &["--config", &config, "--force"]).expect_error(what, needles);
    assert!(
        snapshot(&out) == before,
        "{what}: the earlier run was changed"
    );
}

#[test]
fn missing_demonstration_file() {
    assert_demos_rejected(
        "missing demonstration",
        &[
            "demos/valve/clockwise.json",
            "demos/valve/no_such_demo.json",
            "demos/valve/anticlockwise_elsewhere.json",
        ],
        &["no_such_demo.json"],
    );
}

#[test]
fn malformed_demonstration_json() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(project_root().join("demos/valve/clockwise.json")).unwrap();
    let broken = write_file(dir.path(), "broken_demo.json", &text[..text.len() / 2]);
    assert_demos_rejected(
        "truncated demonstration JSON",
        &[
            "demos/valve/clockwise.json",
            &broken,
            "demos/valve/anticlockwise_elsewhere.json",
        ],
        &["broken_demo.json"],
    );
    // Valid JSON with a field of the wrong type.
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    value["rate_hz"] = serde_json::json!("five");
    let wrong = write_file(dir.path(), "wrong_field.json", &value.to_string());
    assert_demos_rejected(
        "demonstration with a wrong field type",
        &[
            &wrong,
            "demos/valve/anticlockwise.json",
            "demos/valve/anticlockwise_elsewhere.json",
        ],
        &["wrong_field.json", "rate_hz"],
    );
}

#[test]
fn demonstration_of_another_task() {
    assert_demos_rejected(
        "abacus demonstrations for the valve",
        &[
            "demos/valve/clockwise.json",
            "demos/abacus/yellow_at_index.json",
            "demos/valve/anticlockwise_elsewhere.json",
        ],
        &["yellow_at_index.json", "abacus", "valve"],
    );
}

#[test]
fn config_with_wrong_types() {
    assert_config_rejected(
        "string for an integer",
        "[samples]\nper_condition = \"five\"\n",
        &["samples.per_condition"],
    );
    assert_config_rejected(
        "integer for a list",
        "[policy]\nhidden = 64\n",
        &["policy.hidden"],
    );
}

#[test]
fn config_with_impossible_values() {
    assert_config_rejected(
        "negative variance",
        "[controller]\ninitial_variance = -1.0\n",
        &["controller.initial_variance", "-1"],
    );
    for (sigma, got) in [("-1.0", "got -1"), ("nan", "got NaN")] {
        assert_config_rejected(
            "noise smoothing σ not a non-negative number",
            &format!("[controller]\nsmooth_noise_sigma = {sigma}\n"),
            &["controller.smooth_noise_sigma", "non-negative", got],
        );
    }
    assert_config_rejected(
        "per-chamber initial mean of the wrong length",
        "[controller]\ninitial_mean = [1.5, 1.5]\n",
        &["controller.initial_mean", "list of 7", "got a list of 2"],
    );
    assert_config_rejected(
        "initial mean neither a number nor a list",
        "[controller]\ninitial_mean = \"open\"\n",
        &["controller.initial_mean"],
    );
    let phase = |from_s: &str, mean: &str, variance: &str| {
        format!("[[controller.phases]]\nfrom_s = {from_s}\nmean = {mean}\nvariance = {variance}\n")
    };
    let bad_phases: [(&str, String, &[&str]); 4] = [
        (
            "controller phase after the episode's end",
            phase("6.0", "0.5", "0.01"),
            &["controller.phases[0].from_s", "5 s", "got 6"],
        ),
        (
            "controller phases out of order",
            phase("2.0", "0.5", "0.01") + &phase("1.0", "0.5", "0.01"),
            &["controller.phases[1].from_s", "after 2 s"],
        ),
        (
            "controller phase mean of the wrong length",
            phase("1.0", "[0.5]", "0.01"),
            &["controller.phases[0].mean", "list of 7", "got a list of 1"],
        ),
        (
            "controller phase without variance",
            phase("1.0", "0.5", "0.0"),
            &["controller.phases[0].variance", "positive"],
        ),
    ];
    for (what, config_text, needles) in &bad_phases {
        assert_config_rejected(what, config_text, needles);
    }
    assert_config_rejected("zero iterations", "iterations = 0\n", &["iterations"]);
    assert_config_rejected(
        "oracle index out of range",
        "[demos]\noracle_assignment = [0, 1, 7]\n",
        &["demos.oracle_assignment", "7"],
    );
}

#[test]
fn config_with_bad_training_conditions() {
    let valid = VALVE_TRAIN.join(", ");
    let rows: [(&str, &str, &str); 5] = [
        (
            "unknown condition",
            "[\"train_cw\", \"nowhere\"]",
            "`nowhere` is not a placement",
        ),
        (
            "test placement",
            "[\"test_a\"]",
            "`test_a` is a test placement",
        ),
        (
            "duplicate condition",
            "[\"train_cw\", \"train_cw\"]",
            "listed twice",
        ),
        ("empty list", "[]", "empty"),
        ("not a list of names", "\"train_cw\"", ""),
    ];
    for (what, list, why) in rows {
        let message = assert_config_rejected(
            what,
            &format!("conditions = {list}\n"),
            &["conditions", why],
        );
        if !why.is_empty() {
            assert!(
                message.contains(&valid),
                "{what}: lists the valid names: {message}"
            );
        }
    }
    assert_config_rejected(
        "oracle assignment of another length than the conditions",
        "conditions = [\"train_ccw\"]\n[demos]\nselection = \"oracle\"\noracle_assignment = [1, 2]\n",
        &["demos.oracle_assignment", "2 entries", "conditions", "train_ccw"],
    );
}

#[test]
fn config_with_unknown_key_or_bad_syntax() {
    assert_config_rejected("unknown key", "[policy]\nhiden = [8]\n", &["hiden"]);
    assert_config_rejected("unknown table", "[polcy]\nhidden = [8]\n", &["polcy"]);
    assert_config_rejected("not TOML", "[policy\nhidden = [8]\n", &[]);
}

#[test]
fn unwritable_output_folder() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain_file");
    std::fs::write(&file, b"not a folder").unwrap();
    let out = file.join("run");
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    train_valve(&out, &["--config", &config, "--iterations", "1"])
        .expect_error("output under a regular file", &["plain_file"]);
    assert_eq!(std::fs::read(&file).unwrap(), b"not a folder");
}

#[test]
fn existing_output_folder_without_force() {
    let (dir, out) = copy_of_base_run();
    let before = snapshot(&out);
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    train_valve(&out, &["--config", &config, "--iterations", "2"])
        .expect_error("existing run without --force", &["run", "--force"]);
    assert!(snapshot(&out) == before, "the earlier run was changed");
}

/// The SHA-256 of `bytes` as lower-case hex, as checkpoints record it.
fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::{Digest, Sha256};
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Flips the lowest bit of the byte at `at` (a fraction of the length).
fn flip_byte(bytes: &[u8], at: f64) -> Vec<u8> {
    let mut b = bytes.to_vec();
    let i = ((b.len() as f64 * at) as usize).min(b.len() - 1);
    b[i] ^= 1;
    b
}

#[test]
fn corrupted_newest_checkpoint_on_resume() {
    type Corruption = fn(&[u8]) -> Vec<u8>;
    let json = "iteration-0000.json";
    let tensors = "iteration-0000.safetensors";
    // (what, which file, how, what the message must say besides the file's name)
    let corruptions: [(&str, &str, Corruption, &[&str]); 11] = [
        (
            "truncated JSON",
            json,
            |b| b[..b.len() / 3].to_vec(),
            &["corrupted checkpoint", "not valid JSON"],
        ),
        (
            "empty object",
            json,
            |_| b"{}".to_vec(),
            &["corrupted checkpoint", "format_version"],
        ),
        (
            "not JSON",
            json,
            |_| b"\x00\x01garbage".to_vec(),
            &["corrupted checkpoint", "not valid JSON"],
        ),
        (
            "a number of the JSON changed",
            json,
            |b| {
                let text = String::from_utf8(b.to_vec()).unwrap();
                let changed = text.replacen("\"kl_multiplier\": ", "\"kl_multiplier\": 1", 1);
                assert_ne!(text, changed, "the checkpoint has a kl_multiplier");
                changed.into_bytes()
            },
            &[
                "corrupted checkpoint",
                "json_sha256",
                "changed after it was written",
            ],
        ),
        (
            "no checksums",
            json,
            |b| {
                let mut doc: serde_json::Value = serde_json::from_slice(b).unwrap();
                doc.as_object_mut().unwrap().remove("integrity").unwrap();
                serde_json::to_vec(&doc).unwrap()
            },
            &["corrupted checkpoint", "integrity"],
        ),
        (
            "the format of an older version",
            json,
            |_| br#"{"format_version": 2, "completed_iterations": 1, "conditions": []}"#.to_vec(),
            &[
                "format_version",
                "expected 5 (or 4), got 2",
                "older version",
                "--force",
            ],
        ),
        (
            "truncated tensors",
            tensors,
            |b| b[..b.len() / 2].to_vec(),
            &["truncated", "bytes, expected", json],
        ),
        (
            "empty tensors",
            tensors,
            |_| Vec::new(),
            &["truncated", "0 bytes"],
        ),
        (
            "a flipped byte in the tensors' data",
            tensors,
            |b| flip_byte(b, 0.7),
            &["SHA-256", "tensors_sha256", json],
        ),
        (
            "a flipped byte in the tensors' header",
            tensors,
            |b| flip_byte(b, 0.001),
            &["SHA-256", "tensors_sha256"],
        ),
        (
            "tensors with a byte more",
            tensors,
            |b| [b, &b"\0"[..]].concat(),
            &["too long", "bytes, expected"],
        ),
    ];
    for (what, file, corrupt, needles) in corruptions {
        let (dir, out) = copy_of_base_run();
        let path = out.join("checkpoints").join(file);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, corrupt(&bytes)).unwrap();
        let before = snapshot(&out);
        let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
        train_valve(
            &out,
            &["--config", &config, "--iterations", "2", "--resume"],
        )
        .expect_error(what, &[&[file][..], needles].concat());
        assert!(
            snapshot(&out) == before,
            "{what}: the run folder was changed"
        );
    }
    // A checkpoint sampled with other physics (its checksum made to match): refused, naming
    // the parameter, since the continued run would step another simulator.
    let (dir, out) = copy_of_base_run();
    let path = out.join("checkpoints").join(json);
    let mut doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let map = doc.as_object_mut().unwrap();
    let mut integrity = map.remove("integrity").unwrap();
    let iterations = &mut map["physics"]["solver_iterations"];
    let current = iterations.as_u64().unwrap();
    *iterations = serde_json::json!(current + 1);
    let compact = serde_json::to_vec(&doc).unwrap();
    integrity["json_sha256"] = serde_json::json!(sha256_hex(&compact));
    doc.as_object_mut()
        .unwrap()
        .insert("integrity".into(), integrity);
    std::fs::write(&path, serde_json::to_vec_pretty(&doc).unwrap()).unwrap();
    let before = snapshot(&out);
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    train_valve(
        &out,
        &["--config", &config, "--iterations", "2", "--resume"],
    )
    .expect_error(
        "other physics",
        &[
            json,
            "other physics",
            &format!("solver_iterations: {} -> {current}", current + 1),
            "--force",
        ],
    );
    assert!(
        snapshot(&out) == before,
        "other physics: the run folder was changed"
    );
    // A missing tensors file.
    let (dir, out) = copy_of_base_run();
    std::fs::remove_file(out.join("checkpoints").join(tensors)).unwrap();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    train_valve(
        &out,
        &["--config", &config, "--iterations", "2", "--resume"],
    )
    .expect_error(
        "missing tensors",
        &[tensors, "cannot read the tensors of", json],
    );
    // The uncorrupted copy resumes (so the failures above are the corruption's).
    let (dir, out) = copy_of_base_run();
    let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
    train_valve(
        &out,
        &["--config", &config, "--iterations", "2", "--resume"],
    )
    .expect_success("resuming the intact run");
    assert!(out.join("checkpoints/iteration-0001.json").exists());
    assert!(
        !out.join("checkpoints").join(json).exists()
            && !out.join("checkpoints").join(tensors).exists(),
        "the older checkpoint was removed"
    );
}

/// `run.mcap` is the run's only log, which `--resume` reads back: a truncated, altered,
/// missing or empty one is refused, naming it, and the folder is left as it was.
#[test]
fn corrupted_run_log_on_resume() {
    type Corruption = fn(&Path);
    let cases: [(&str, Corruption, &[&str]); 4] = [
        (
            "truncated",
            |p| {
                let b = std::fs::read(p).unwrap();
                std::fs::write(p, &b[..b.len() / 2]).unwrap();
            },
            &["corrupted run log"],
        ),
        (
            "a flipped byte in a chunk",
            |p| {
                let b = std::fs::read(p).unwrap();
                let summary = mcap::Summary::read(&b).unwrap().unwrap();
                let chunk = &summary.chunk_indexes[0];
                let at = chunk.chunk_start_offset + chunk.chunk_length / 2;
                std::fs::write(p, flip_byte(&b, at as f64 / b.len() as f64)).unwrap();
            },
            &["corrupted run log"],
        ),
        (
            "missing",
            |p| std::fs::remove_file(p).unwrap(),
            &["cannot resume", "missing"],
        ),
        (
            "empty",
            |p| std::fs::write(p, b"").unwrap(),
            &["corrupted run log"],
        ),
    ];
    for (what, corrupt, needles) in cases {
        let (dir, out) = copy_of_base_run();
        assert!(
            !out.join("log").exists(),
            "no log segments besides run.mcap"
        );
        corrupt(&out.join("run.mcap"));
        let before = snapshot(&out);
        let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
        train_valve(
            &out,
            &["--config", &config, "--iterations", "2", "--resume"],
        )
        .expect_error(what, &[&["run.mcap"][..], needles].concat());
        assert!(
            snapshot(&out) == before,
            "{what}: the run folder was changed"
        );
    }
}
