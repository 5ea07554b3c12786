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
    check_mcap_of(mcap, ITERATIONS, 1)
}

/// [`check_mcap`] of a run of `iterations` with `[log] rollouts_every = every`.
fn check_mcap_of(mcap: &Path, iterations: usize, every: usize) -> Run {
    let output = Command::new(python())
        .arg(project_root().join("tests/check_mcap.py"))
        .arg(mcap)
        .args(["--conditions", &VALVE_TRAIN.join(",")])
        .args(["--iterations", &iterations.to_string()])
        .args(["--rollouts-every", &every.to_string()])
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
            samples > 0 && samples.is_multiple_of(3 * ITERATIONS as u64),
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
        std::fs::read(project_root().join(format!("crates/run/schemas/{name}.json"))).unwrap()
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

/// The panel ids at the leaves of a Foxglove layout tree (`{first, second, direction}` splits,
/// or a panel id string).
fn layout_panels(node: &serde_json::Value, out: &mut Vec<String>) -> Result<(), String> {
    match node {
        serde_json::Value::String(id) => out.push(id.clone()),
        serde_json::Value::Object(split) => {
            for side in ["first", "second"] {
                layout_panels(
                    split
                        .get(side)
                        .ok_or_else(|| format!("a layout split without `{side}`: {node}"))?,
                    out,
                )?;
            }
        }
        other => {
            return Err(format!(
                "a layout node that is neither a panel id nor a split: {other}"
            ))
        }
    }
    Ok(())
}

/// The values a Foxglove message path (the part after its topic) picks from `message`. The
/// subset of the syntax the layout uses: `.field`, `[:]`, `[N]` and `{field==literal}` filters.
fn message_path_values<'a>(
    message: &'a serde_json::Value,
    rest: &str,
) -> Result<Vec<&'a serde_json::Value>, String> {
    let mut values = vec![message];
    let mut s = rest;
    while !s.is_empty() {
        if let Some(tail) = s.strip_prefix('.') {
            let end = tail.find(['.', '[', '{']).unwrap_or(tail.len());
            let field = &tail[..end];
            values = values
                .into_iter()
                .map(|v| {
                    v.get(field)
                        .ok_or_else(|| format!("no field `{field}` in {v}"))
                })
                .collect::<Result<_, _>>()?;
            s = &tail[end..];
        } else if let Some(tail) = s.strip_prefix('[') {
            let end = tail.find(']').ok_or("an unclosed `[`")?;
            let index = &tail[..end];
            let mut next = Vec::new();
            for v in values {
                let items = v.as_array().ok_or_else(|| format!("`[{index}]` on {v}"))?;
                if index == ":" {
                    next.extend(items);
                } else {
                    let i: usize = index.parse().map_err(|_| format!("index `{index}`"))?;
                    next.push(items.get(i).ok_or_else(|| format!("no item {i} in {v}"))?);
                }
            }
            values = next;
            s = &tail[end + 1..];
        } else if let Some(tail) = s.strip_prefix('{') {
            let end = tail.find('}').ok_or("an unclosed `{`")?;
            let (field, literal) = tail[..end]
                .split_once("==")
                .ok_or_else(|| format!("a filter that is not `field==value`: {}", &tail[..end]))?;
            let want: serde_json::Value = serde_json::from_str(literal)
                .map_err(|_| format!("a filter value that is not a JSON literal: {literal}"))?;
            values.retain(|v| v.get(field) == Some(&want));
            s = &tail[end + 1..];
        } else {
            return Err(format!("unsupported message path syntax at `{s}`"));
        }
    }
    Ok(values)
}

/// Checks a Foxglove layout against a run log: every panel of the layout tree has its config
/// (and every config a place in the tree); the 3D panel's topics are SceneUpdates, the Log
/// panel's a foxglove.Log; every Plot path names a topic of the log and picks exactly one
/// number from each of its messages.
fn check_layout(layout: &serde_json::Value, log: &[LogMessage]) -> Result<(), String> {
    let configs = layout["configById"]
        .as_object()
        .ok_or("no `configById` object")?;
    for key in ["globalVariables", "userNodes"] {
        if !layout[key].is_object() {
            return Err(format!("no `{key}` object"));
        }
    }
    let mut panels = Vec::new();
    layout_panels(&layout["layout"], &mut panels)?;
    for id in &panels {
        if !configs.contains_key(id) {
            return Err(format!(
                "panel {id} of the layout tree has no config in configById"
            ));
        }
    }
    for id in configs.keys() {
        if !panels.contains(id) {
            return Err(format!("config {id} is not in the layout tree"));
        }
    }
    let schema_of = |topic: &str| -> Result<String, String> {
        log.iter()
            .find(|m| m.topic == topic)
            .map(|m| m.schema_name.clone())
            .ok_or_else(|| format!("topic {topic} is not in the run log"))
    };
    let mut kinds = std::collections::BTreeSet::new();
    for (id, config) in configs {
        let kind = id
            .split_once('!')
            .ok_or_else(|| format!("panel id {id} without `!`"))?
            .0;
        kinds.insert(kind);
        match kind {
            "3D" => {
                let topics = config["topics"]
                    .as_object()
                    .ok_or_else(|| format!("{id}: no topics"))?;
                for (topic, settings) in topics {
                    let schema = schema_of(topic)?;
                    if schema != "foxglove.SceneUpdate" {
                        return Err(format!("{id}: {topic} is a {schema}, not a SceneUpdate"));
                    }
                    if settings["visible"] != true {
                        return Err(format!("{id}: {topic} is not visible"));
                    }
                }
                let follow = config["followTf"].to_string();
                let frames: std::collections::BTreeSet<_> = log
                    .iter()
                    .filter(|m| topics.contains_key(&m.topic))
                    .flat_map(|m| m.body["entities"].as_array().cloned().unwrap_or_default())
                    .map(|e| e["frame_id"].to_string())
                    .collect();
                if frames.is_empty() || frames.iter().any(|f| *f != follow) {
                    return Err(format!(
                        "{id}: follows {}, the scene's frames are {frames:?}",
                        config["followTf"]
                    ));
                }
            }
            "Plot" => {
                let paths = config["paths"]
                    .as_array()
                    .ok_or_else(|| format!("{id}: no paths"))?;
                if paths.is_empty() {
                    return Err(format!("{id}: no paths"));
                }
                for p in paths {
                    let path = p["value"]
                        .as_str()
                        .ok_or_else(|| format!("{id}: a path without value"))?;
                    let end = path.find(['.', '[', '{']).unwrap_or(path.len());
                    let (topic, rest) = path.split_at(end);
                    schema_of(topic)?;
                    for m in log.iter().filter(|m| m.topic == topic) {
                        let values = message_path_values(&m.body, rest).map_err(|e| {
                            format!("{id}: {path} on {topic} message {}: {e}", m.sequence)
                        })?;
                        if values.len() != 1 || !values[0].is_number() {
                            return Err(format!(
                                "{id}: {path} picks {values:?} from {topic} message {}, not one number",
                                m.sequence
                            ));
                        }
                    }
                }
            }
            "RosOut" => {
                let topic = config["topicToRender"]
                    .as_str()
                    .ok_or_else(|| format!("{id}: no topicToRender"))?;
                let schema = schema_of(topic)?;
                if schema != "foxglove.Log" {
                    return Err(format!("{id}: {topic} is a {schema}, not a foxglove.Log"));
                }
            }
            other => {
                return Err(format!(
                    "{id}: a panel type ({other}) this check does not know"
                ))
            }
        }
    }
    for kind in ["3D", "Plot", "RosOut"] {
        if !kinds.contains(kind) {
            return Err(format!("no {kind} panel"));
        }
    }
    Ok(())
}

/// docs/foxglove-layout.json fits the log a valve run writes, and the check of it fails on a
/// panel without its config, a topic the log lacks and a misspelt plot field.
#[test]
fn foxglove_layout_fits_the_run_log() {
    let path = project_root().join("docs/foxglove-layout.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let layout: serde_json::Value =
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: not JSON: {e}", path.display()));
    let log = read_log(&run().join("run.mcap"));
    check_layout(&layout, &log).unwrap_or_else(|e| panic!("{}: {e}", path.display()));

    let mut no_config = layout.clone();
    no_config["configById"]
        .as_object_mut()
        .unwrap()
        .remove("Plot!kl");
    let e = check_layout(&no_config, &log).unwrap_err();
    assert!(e.contains("Plot!kl") && e.contains("no config"), "{e}");

    let mut other_topic = layout.clone();
    let topics = other_topic["configById"]["3D!scene"]["topics"]
        .as_object_mut()
        .unwrap();
    topics.insert(
        "/scene/test_cw".into(),
        serde_json::json!({"visible": true}),
    );
    let e = check_layout(&other_topic, &log).unwrap_err();
    assert!(
        e.contains("/scene/test_cw") && e.contains("not in the run log"),
        "{e}"
    );

    let misspelt = text.replace("}.mean_cost", "}.mean_costs");
    assert_ne!(misspelt, text);
    let e = check_layout(&serde_json::from_str(&misspelt).unwrap(), &log).unwrap_err();
    assert!(e.contains("mean_costs"), "{e}");
}

/// `[log] rollouts_every = 2` over three iterations keeps the rollout topics of iterations 0
/// and 2 (a multiple of 2, and the last) and drops iteration 1's, while the metrics,
/// correspondence weights and log lines stay at every iteration.
#[test]
fn rollouts_every_keeps_the_rollouts_of_every_nth_and_the_last_iteration() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!("{SHORT_CONFIG}\n[log]\nrollouts_every = 2\n");
    let config = write_file(dir.path(), "every2.toml", &text);
    let out = dir.path().join("run");
    train_valve(&out, &["--config", &config, "--iterations", "3"]).expect_success("training");
    let log = gps_run::runlog::McapLog::read(&out.join("run.mcap")).unwrap();
    let mut iterations: std::collections::BTreeMap<String, std::collections::BTreeSet<u64>> =
        Default::default();
    let mut scene_messages = 0;
    for (topic, _, data) in log.messages() {
        if topic.starts_with("/scene/") {
            scene_messages += 1;
            continue;
        }
        let message: serde_json::Value = serde_json::from_slice(data).unwrap();
        if let Some(k) = message["iteration"].as_u64() {
            let family = topic.split('/').nth(1).unwrap_or_default().to_string();
            iterations.entry(family).or_default().insert(k);
        }
    }
    let set = |ks: &[u64]| {
        ks.iter()
            .copied()
            .collect::<std::collections::BTreeSet<u64>>()
    };
    assert_eq!(iterations["samples"], set(&[0, 2]));
    assert_eq!(iterations["metrics"], set(&[0, 1, 2]));
    assert_eq!(iterations["correspondence"], set(&[0, 1, 2]));
    // One scene per condition and kept iteration, as many frames as the default run's
    // per iteration: two thirds of the default's count over three iterations.
    let default_log = gps_run::runlog::McapLog::read(&run().join("run.mcap")).unwrap();
    let default_scenes = default_log
        .messages()
        .filter(|(t, _, _)| t.starts_with("/scene/"))
        .count();
    assert_eq!(scene_messages, default_scenes / ITERATIONS * 2);
    // The independent reader agrees, told the run's rollouts_every, and refuses the log as a
    // run that kept every iteration's rollouts.
    check_mcap_of(&out.join("run.mcap"), 3, 2).expect_success("check_mcap.py --rollouts-every 2");
    let every = check_mcap_of(&out.join("run.mcap"), 3, 1);
    assert!(!every.status.success());
    assert!(
        every.stderr.contains("expected [0, 1, 2]"),
        "{}",
        every.stderr
    );
}
