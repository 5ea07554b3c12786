//! The methods compared in the paper's experiments, per task: ours (demonstration selection),
//! the trained baselines (single demonstration 1 and 2, oracle assignment; each a TOML
//! override of the task's preset) and the hand-designed open-loop baselines (hand-sim's
//! scripted pressure sequences), and the evaluation of a hand-designed baseline.

use std::path::PathBuf;

use crate::error::CliError;
use crate::eval::{evaluate, write_report, EvalReport, EvalSettings};

/// The training-config overrides of the trained baselines, shipped with the binary:
/// (task, method, TOML overlay applied on top of the task's preset).
const VARIANTS: [(&str, &str, &str); 6] = [
    (
        "valve",
        "single_demo_1",
        include_str!("../presets/variants/valve_single_demo_1.toml"),
    ),
    (
        "valve",
        "single_demo_2",
        include_str!("../presets/variants/valve_single_demo_2.toml"),
    ),
    (
        "valve",
        "oracle",
        include_str!("../presets/variants/valve_oracle.toml"),
    ),
    (
        "abacus",
        "single_demo_1",
        include_str!("../presets/variants/abacus_single_demo_1.toml"),
    ),
    (
        "abacus",
        "single_demo_2",
        include_str!("../presets/variants/abacus_single_demo_2.toml"),
    ),
    (
        "abacus",
        "oracle",
        include_str!("../presets/variants/abacus_oracle.toml"),
    ),
];

/// The hand-designed baselines: (task, method, hand-sim sequence). The valve's is the
/// ring-finger sequence (hand-sim documents the placements it was designed for); the
/// abacus has one per finger, as in the paper.
const HAND_DESIGNED: [(&str, &str, &str); 4] = [
    ("valve", "hand_designed", "ring"),
    ("abacus", "hand_designed_1", "index"),
    ("abacus", "hand_designed_2", "middle"),
    ("bottle", "hand_designed", "grasp"),
];

/// How a method's policy comes about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MethodKind {
    /// Trained by `gps-cli train` from the task's preset, overridden by `variant` (TOML) if any.
    Trained { variant: Option<&'static str> },
    /// A hand-sim scripted open-loop sequence.
    HandDesigned { sequence: &'static str },
}

/// One method of one task's experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Method {
    /// The report's method name (`ours`, `oracle`, `single_demo_1`, `hand_designed_2`, ...).
    pub name: &'static str,
    pub kind: MethodKind,
}

/// The methods of a task's experiment in the paper's order: ours, single demonstration 1
/// and 2, oracle, hand-designed (valve and abacus); ours and hand-designed (bottle, which has
/// one demonstration, so its single-demonstration and oracle variants equal ours).
pub fn methods(task: hand_sim::Task) -> Vec<Method> {
    let name = task.name();
    let mut list = vec![Method {
        name: "ours",
        kind: MethodKind::Trained { variant: None },
    }];
    list.extend(
        VARIANTS
            .iter()
            .filter(|(t, _, _)| *t == name)
            .map(|&(_, m, toml)| Method {
                name: m,
                kind: MethodKind::Trained {
                    variant: Some(toml),
                },
            }),
    );
    list.extend(
        HAND_DESIGNED
            .iter()
            .filter(|(t, _, _)| *t == name)
            .map(|&(_, m, s)| Method {
                name: m,
                kind: MethodKind::HandDesigned { sequence: s },
            }),
    );
    list
}

/// The (method name, sequence) of a hand-designed evaluation: `sequence` (any of hand-sim's
/// sequences of the task) wins over `method`; a sequence without a baseline name is reported
/// as `hand_designed_<sequence>`.
pub fn resolve_hand_designed(
    task: hand_sim::Task,
    method: &str,
    sequence: Option<&str>,
) -> Result<(String, &'static str), CliError> {
    let ours: Vec<&(&str, &str, &str)> = HAND_DESIGNED
        .iter()
        .filter(|(t, _, _)| *t == task.name())
        .collect();
    if let Some(seq) = sequence {
        let known = hand_sim::scripted::sequence_names(task);
        let Some(&seq) = known.iter().find(|s| **s == seq) else {
            return Err(CliError::Usage(format!(
                "--sequence: task `{}` has no open-loop sequence `{seq}`; expected one of: {}",
                task.name(),
                known.join(", ")
            )));
        };
        let name = ours
            .iter()
            .find(|(_, _, s)| *s == seq)
            .map(|(_, m, _)| m.to_string())
            .unwrap_or_else(|| format!("hand_designed_{seq}"));
        return Ok((name, seq));
    }
    ours.iter()
        .find(|(_, m, _)| *m == method)
        .map(|(_, m, s)| (m.to_string(), *s))
        .ok_or_else(|| {
            CliError::Usage(format!(
                "--method: task `{}` has no hand-designed baseline `{method}`; expected one of: {}",
                task.name(),
                ours.iter()
                    .map(|(_, m, _)| *m)
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })
}

/// The parsed `eval --method hand_designed...` arguments.
pub struct HandDesignedArgs {
    pub task: String,
    pub method: String,
    pub sequence: Option<String>,
    pub settings: EvalSettings,
    /// Report folder (default `runs/eval/<task>_<method>`).
    pub out: Option<PathBuf>,
}

/// The `run` field of a hand-designed baseline's report.
pub fn hand_designed_run(sequence: &str) -> String {
    format!("hand-sim scripted open-loop sequence `{sequence}`")
}

/// Evaluates a hand-designed baseline: plays its open-loop sequence from every chosen
/// placement, `samples` times with per-sample seeds (placement jitter and sensor noise vary;
/// the actions do not), and writes `report.json` and `report.md`, and with `--trace` the
/// traces, whose pages ghost the task's shipped demonstrations (a baseline has no run).
pub fn run_hand_designed(args: &HandDesignedArgs) -> Result<EvalReport, CliError> {
    let task = hand_sim::Task::from_name(&args.task).map_err(|e| CliError::Usage(e.to_string()))?;
    let (method, sequence) = resolve_hand_designed(task, &args.method, args.sequence.as_deref())?;
    let ghosts = if args.settings.trace {
        let preset = crate::config::TrainConfig::load(&args.task, None)?;
        crate::eval::ghost_demos(&args.task, &preset.demos.files)?
    } else {
        Vec::new()
    };
    let report = evaluate_hand_designed(task, &method, sequence, &args.settings)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs/eval").join(format!("{}_{method}", args.task)));
    write_report(&report, &out, &ghosts)?;
    Ok(report)
}

/// The report of `sequence` on `task`, named `method`.
pub fn evaluate_hand_designed(
    task: hand_sim::Task,
    method: &str,
    sequence: &str,
    settings: &EvalSettings,
) -> Result<EvalReport, CliError> {
    let policy =
        hand_sim::scripted::open_loop_policy(task, sequence).map_err(CliError::simulator)?;
    let scene =
        hand_sim::Scene::new(task, hand_sim::HandParams::default()).map_err(CliError::simulator)?;
    evaluate(
        &scene,
        &policy,
        method,
        &hand_designed_run(sequence),
        settings,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use hand_sim::Task;
    use std::path::Path;

    #[test]
    fn methods_follow_the_paper() {
        let names = |t| methods(t).iter().map(|m| m.name).collect::<Vec<_>>();
        assert_eq!(
            names(Task::Valve),
            [
                "ours",
                "single_demo_1",
                "single_demo_2",
                "oracle",
                "hand_designed"
            ]
        );
        assert_eq!(
            names(Task::Abacus),
            [
                "ours",
                "single_demo_1",
                "single_demo_2",
                "oracle",
                "hand_designed_1",
                "hand_designed_2"
            ]
        );
        assert_eq!(names(Task::Bottle), ["ours", "hand_designed"]);
    }

    #[test]
    fn variants_are_valid_overrides_with_distinct_demos() {
        for task in ["valve", "abacus"] {
            let mut singles = Vec::new();
            for (t, method, toml_text) in VARIANTS.iter().filter(|(t, _, _)| *t == task) {
                let dir = tempfile::tempdir().unwrap();
                let path = dir.path().join(format!("{t}_{method}.toml"));
                std::fs::write(&path, toml_text).unwrap();
                let config = crate::config::TrainConfig::load(t, Some(&path)).unwrap();
                assert_eq!(crate::eval::method_name(&config), *method);
                if config.demos.selection == crate::config::Selection::Single {
                    singles.push(config.demos.single_demo);
                    // The paper's single-demo baseline: one controller, at the placement
                    // where its demonstration was recorded (the demo's provenance).
                    let file = &config.demos.files[config.demos.single_demo];
                    let demo: serde_json::Value = serde_json::from_slice(
                        &std::fs::read(
                            Path::new(env!("CARGO_MANIFEST_DIR"))
                                .join("../..")
                                .join(file),
                        )
                        .unwrap(),
                    )
                    .unwrap();
                    let recorded_at = demo["provenance"]["details"]["condition"].as_str();
                    assert_eq!(
                        config
                            .conditions
                            .iter()
                            .map(String::as_str)
                            .collect::<Vec<_>>(),
                        [recorded_at.unwrap()],
                        "{task} {method}"
                    );
                }
            }
            assert_eq!(singles.len(), 2, "{task}");
            assert_ne!(
                singles[0], singles[1],
                "{task}: the two single-demo baselines must differ"
            );
        }
    }

    #[test]
    fn hand_designed_names_resolve() {
        assert_eq!(
            resolve_hand_designed(Task::Abacus, "hand_designed_2", None).unwrap(),
            ("hand_designed_2".to_string(), "middle")
        );
        assert_eq!(
            resolve_hand_designed(Task::Valve, "hand_designed", Some("middle")).unwrap(),
            ("hand_designed_middle".to_string(), "middle")
        );
        assert_eq!(
            resolve_hand_designed(Task::Abacus, "hand_designed", Some("index"))
                .unwrap()
                .0,
            "hand_designed_1"
        );
        let err = resolve_hand_designed(Task::Abacus, "hand_designed", None)
            .unwrap_err()
            .to_string();
        assert!(err.contains("hand_designed_1, hand_designed_2"), "{err}");
        let err = resolve_hand_designed(Task::Bottle, "hand_designed", Some("twist"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("`twist`") && err.contains("grasp"), "{err}");
    }
}
