//! `gps-cli eval --json`: the report shape scripts rely on,
//! `{"task","method","run","placements":[{"name","split","samples":[{"seed","measures"}],"mean","std"}]}`,
//! the same report in RUN/eval/report.json, and errors for a run that is not one.

mod common;

use common::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const SAMPLES: usize = 3;

fn trained_run() -> &'static Path {
    static RUN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &RUN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let config = write_file(dir.path(), "short.toml", SHORT_CONFIG);
        let out = dir.path().join("run");
        train_valve(&out, &["--config", &config, "--iterations", "2"]).expect_success("training");
        (dir, out)
    })
    .1
}

fn keys(v: &Value) -> Vec<&str> {
    let mut k: Vec<&str> = v.as_object().unwrap().keys().map(|s| s.as_str()).collect();
    k.sort();
    k
}

fn eval_json(run: &Path, extra: &[&str]) -> Value {
    let mut args = vec![
        "eval".to_string(),
        "--task".into(),
        "valve".into(),
        "--run".into(),
        run.display().to_string(),
        "--json".into(),
        "--samples".into(),
        SAMPLES.to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let out = gps_cli(args).expect_success("eval").stdout;
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("eval --json: {e}:\n{out}"))
}

#[test]
fn eval_json_has_the_documented_shape() {
    let run = trained_run();
    let report = eval_json(run, &[]);
    assert_eq!(keys(&report), ["method", "placements", "run", "task"]);
    assert_eq!(report["task"], "valve");
    assert_eq!(report["method"], "ours");
    assert_eq!(report["run"], run.display().to_string());
    let placements = report["placements"].as_array().unwrap();
    let names: Vec<&str> = placements
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["test_a", "test_b", "test_c", "test_d"],
        "the valve's test placements"
    );
    let mut seeds = std::collections::BTreeSet::new();
    for p in placements {
        assert_eq!(keys(p), ["mean", "name", "samples", "split", "std"]);
        assert_eq!(p["split"], "test");
        let samples = p["samples"].as_array().unwrap();
        assert_eq!(samples.len(), SAMPLES);
        let mut rotations = Vec::new();
        for s in samples {
            assert_eq!(keys(s), ["measures", "seed"]);
            assert!(
                seeds.insert(s["seed"].as_u64().unwrap()),
                "seeds are distinct"
            );
            assert_eq!(keys(&s["measures"]), ["rotation_deg"]);
            let r = s["measures"]["rotation_deg"].as_f64().unwrap();
            assert!(r.is_finite() && r >= 0.0, "rotation from centre {r}");
            rotations.push(r);
        }
        let mean = rotations.iter().sum::<f64>() / SAMPLES as f64;
        let std =
            (rotations.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / SAMPLES as f64).sqrt();
        assert!((p["mean"]["rotation_deg"].as_f64().unwrap() - mean).abs() < 1e-9);
        assert!((p["std"]["rotation_deg"].as_f64().unwrap() - std).abs() < 1e-9);
        eprintln!(
            "{}: rotation {mean:.1} ± {std:.1} deg ({SAMPLES} samples, 2-iteration run)",
            p["name"]
        );
    }
    // The same report on disk, and a Markdown table with a row per placement.
    let saved: Value =
        serde_json::from_slice(&std::fs::read(run.join("eval/report.json")).unwrap()).unwrap();
    assert_eq!(saved, report);
    let md = std::fs::read_to_string(run.join("eval/report.md")).unwrap();
    for name in names {
        assert!(md.contains(&format!("| {name} | test |")), "{md}");
    }
    // Deterministic: the same seed gives the same report.
    assert_eq!(eval_json(run, &[]), report);
}

#[test]
fn eval_all_placements_includes_the_training_ones() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let report = eval_json(
        trained_run(),
        &["--placements", "all", "--out", out.to_str().unwrap()],
    );
    let splits: Vec<(&str, &str)> = report["placements"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["name"].as_str().unwrap(), p["split"].as_str().unwrap()))
        .collect();
    for c in VALVE_TRAIN {
        assert!(splits.contains(&(c, "train")), "{splits:?}");
    }
    assert_eq!(splits.iter().filter(|(_, s)| *s == "test").count(), 4);
    assert_eq!(splits.iter().filter(|(_, s)| *s == "validation").count(), 6);
    assert!(out.join("report.json").exists() && out.join("report.md").exists());
}

/// `--placements train,validation` (what settings are chosen on) evaluates exactly those
/// splits, and a placement's samples are the same whichever set it is evaluated in (its
/// seeds depend on its index only); an unknown split is refused with the valid ones listed.
#[test]
fn eval_placements_take_a_comma_list_of_splits() {
    let chosen = eval_json(trained_run(), &["--placements", "train,validation"]);
    let all = eval_json(trained_run(), &["--placements", "all"]);
    let chosen = chosen["placements"].as_array().unwrap();
    let splits: Vec<&str> = chosen
        .iter()
        .map(|p| p["split"].as_str().unwrap())
        .collect();
    assert_eq!(splits.len(), 9, "{splits:?}");
    assert!(
        splits.iter().all(|s| *s == "train" || *s == "validation"),
        "{splits:?}"
    );
    for p in chosen {
        let same = all["placements"]
            .as_array()
            .unwrap()
            .iter()
            .find(|q| q["name"] == p["name"])
            .unwrap();
        assert_eq!(p["samples"], same["samples"], "{}", p["name"]);
    }
    let bad = gps_cli([
        "eval",
        "--task",
        "valve",
        "--run",
        trained_run().to_str().unwrap(),
        "--placements",
        "train,held_out",
    ]);
    expect_unparsed(bad, &["held_out", "train, validation, test, all"]);
}

/// A command line clap refuses: exit 2, no panic, every needle in the message.
fn expect_unparsed(run: Run, needles: &[&str]) {
    assert_eq!(run.status.code(), Some(2), "{}", run.stderr);
    assert!(!run.stderr.contains("panicked"), "{}", run.stderr);
    for needle in needles {
        assert!(
            run.stderr.contains(needle),
            "no `{needle}` in:\n{}",
            run.stderr
        );
    }
}

/// `--offsets` evaluates the generalization curve's placements (`offset_<cm>`, split
/// `offset`) and draws generalization.svg; the abacus, which has no placement axis, and a
/// malformed range get clear errors.
#[test]
fn eval_offsets_draw_the_generalization_curve() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("curve");
    let report = eval_json(
        trained_run(),
        &["--offsets=-4.25:-1.25:1.5", "--out", out.to_str().unwrap()],
    );
    let names: Vec<(&str, &str)> = report["placements"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p["name"].as_str().unwrap(), p["split"].as_str().unwrap()))
        .collect();
    assert_eq!(
        names,
        [
            ("offset_-4.25", "offset"),
            ("offset_-2.75", "offset"),
            ("offset_-1.25", "offset")
        ]
    );
    let svg = std::fs::read_to_string(out.join("generalization.svg")).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("ours"),
        "{}",
        &svg[..200]
    );
    gps_cli([
        "eval",
        "--task",
        "abacus",
        "--method",
        "hand_designed_1",
        "--offsets",
        "0,1",
    ])
    .expect_error("abacus", &["abacus", "no placement axis"]);
    expect_unparsed(
        gps_cli([
            "eval",
            "--task",
            "valve",
            "--method",
            "hand_designed",
            "--offsets",
            "1:0:0.5",
        ]),
        &["--offsets", "START:STOP:STEP"],
    );
    expect_unparsed(
        gps_cli([
            "eval",
            "--task",
            "valve",
            "--method",
            "hand_designed",
            "--vent",
            "pinky",
        ]),
        &["--vent", "pinky", "little"],
    );
}

/// `--trace` writes one file per sample whose steps are the rollout's, whose signed simulator
/// rotation has the reported absolute rotation as its size, and leaves the report unchanged;
/// an HTML page per sample beside it.
#[test]
fn eval_trace_writes_each_rollout() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let out_arg = out.to_str().unwrap();
    let report = eval_json(trained_run(), &["--trace", "--out", out_arg]);
    assert_eq!(report, eval_json(trained_run(), &[]));
    let traces = out.join("traces");
    let mut count = 0;
    for p in report["placements"].as_array().unwrap() {
        let name = p["name"].as_str().unwrap();
        for (n, s) in p["samples"].as_array().unwrap().iter().enumerate() {
            let path = traces.join(format!("{name}_{n}.json"));
            let text = std::fs::read_to_string(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let trace: Value = serde_json::from_str(&text).unwrap();
            assert_eq!(trace["placement"], name);
            assert_eq!(trace["seed"], s["seed"]);
            assert_eq!(
                trace["marker_names"],
                serde_json::json!(["lever_a", "lever_b"])
            );
            let steps = trace["steps"].as_array().unwrap();
            assert_eq!(steps.len(), 25, "{}", path.display());
            for step in steps {
                assert_eq!(step["action"].as_array().unwrap().len(), 7);
                assert_eq!(step["pressures_kpa"].as_array().unwrap().len(), 7);
                assert_eq!(step["markers_m"].as_array().unwrap().len(), 2);
            }
            let signed = trace["simulator_measures"]["rotation_deg"]
                .as_f64()
                .unwrap();
            let reported = s["measures"]["rotation_deg"].as_f64().unwrap();
            assert!(
                (signed.abs() - reported).abs() < 1e-9,
                "{signed} vs {reported}"
            );
            count += 1;
        }
    }
    assert_eq!(count, 4 * SAMPLES);
    // Beside each JSON trace its HTML page (tests/e2e_trace_html.rs), whose ghosts are the
    // run's configured demonstrations.
    assert_eq!(std::fs::read_dir(&traces).unwrap().count(), 2 * count);
    let page = std::fs::read_to_string(traces.join("test_a_0.html")).unwrap();
    for demo in ["clockwise", "anticlockwise", "anticlockwise_elsewhere"] {
        assert!(page.contains(&format!(r#"{{"name":"{demo}","positions""#)));
    }
    let written: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(written, report, "the report JSON carries no traces");
}

#[test]
fn eval_of_something_that_is_not_a_run_fails_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let args = |run: &Path, task: &str| {
        vec![
            "eval".to_string(),
            "--task".into(),
            task.into(),
            "--run".into(),
            run.display().to_string(),
            "--samples".into(),
            "1".into(),
        ]
    };
    gps_cli(args(&empty, "valve")).expect_error("empty folder", &["config.toml"]);
    gps_cli(args(trained_run(), "abacus"))
        .expect_error("another task's run", &["config.toml", "valve", "abacus"]);
    let no_policy = dir.path().join("no_policy");
    copy_tree(trained_run(), &no_policy);
    std::fs::remove_file(no_policy.join("policy.json")).unwrap();
    gps_cli(args(&no_policy, "valve")).expect_error("run without policy", &["policy.json"]);
    let bad_policy = dir.path().join("bad_policy");
    copy_tree(trained_run(), &bad_policy);
    std::fs::write(bad_policy.join("policy.json"), b"{\"format_version\": 1}").unwrap();
    gps_cli(args(&bad_policy, "valve")).expect_error("corrupted policy", &["policy.json"]);
}
