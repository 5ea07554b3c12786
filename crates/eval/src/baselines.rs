//! The methods compared in the paper's experiments, per task: ours (demonstration selection),
//! the trained baselines (single demonstration 1 and 2, oracle assignment; each a TOML
//! override of the task's preset) and the hand-designed open-loop baselines (hand-sim's
//! scripted pressure sequences), and the evaluation of a hand-designed baseline. Beyond the
//! paper, every task also has `ours_mdgps`: ours trained by MDGPS instead of BADMM (an
//! override too), which no claim is about.

use std::path::PathBuf;

use hand_sim::scripted::Sequence;
use hand_sim::Task;

use crate::error::EvalError;
use crate::eval::{evaluate, write_report, EvalSettings};
use crate::method::Method;
use crate::report::EvalReport;

/// The training-config overrides of the trained baselines and of `ours_mdgps`, shipped with
/// the binary: (task, method, TOML overlay applied on top of the task's preset).
const VARIANTS: [(Task, Method, &str); 10] = [
    (
        Task::Valve,
        Method::OursMdgps,
        include_str!("../presets/variants/valve_ours_mdgps.toml"),
    ),
    (
        Task::Valve,
        Method::SingleDemo(1),
        include_str!("../presets/variants/valve_single_demo_1.toml"),
    ),
    (
        Task::Valve,
        Method::SingleDemo(2),
        include_str!("../presets/variants/valve_single_demo_2.toml"),
    ),
    (
        Task::Valve,
        Method::Oracle,
        include_str!("../presets/variants/valve_oracle.toml"),
    ),
    (
        Task::Valve,
        Method::OursDense,
        include_str!("../presets/variants/valve_ours_dense.toml"),
    ),
    (
        Task::Abacus,
        Method::OursMdgps,
        include_str!("../presets/variants/abacus_ours_mdgps.toml"),
    ),
    (
        Task::Abacus,
        Method::SingleDemo(1),
        include_str!("../presets/variants/abacus_single_demo_1.toml"),
    ),
    (
        Task::Abacus,
        Method::SingleDemo(2),
        include_str!("../presets/variants/abacus_single_demo_2.toml"),
    ),
    (
        Task::Abacus,
        Method::Oracle,
        include_str!("../presets/variants/abacus_oracle.toml"),
    ),
    (
        Task::Bottle,
        Method::OursMdgps,
        include_str!("../presets/variants/bottle_ours_mdgps.toml"),
    ),
];

/// The hand-designed baselines: (method, hand-sim sequence), each of its sequence's task.
/// The valve's is the ring-finger sequence (hand-sim documents the placements it was
/// designed for); the abacus has one per finger, as in the paper.
const HAND_DESIGNED: [(Method, Sequence); 4] = [
    (Method::HandDesigned, Sequence::ValveRing),
    (Method::HandDesignedN(1), Sequence::AbacusIndex),
    (Method::HandDesignedN(2), Sequence::AbacusMiddle),
    (Method::HandDesigned, Sequence::BottleGrasp),
];

/// How a method's policy comes about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MethodKind {
    /// Trained by `gps-cli train` from the task's preset, overridden by `variant` (TOML) if any.
    Trained { variant: Option<&'static str> },
    /// A hand-sim scripted open-loop sequence (of the task).
    HandDesigned { sequence: Sequence },
}

/// One method of one task's experiment and how its policy comes about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MethodSpec {
    pub method: Method,
    pub kind: MethodKind,
}

/// The methods of a task's experiment in the paper's order: ours, single demonstration 1
/// and 2, oracle, hand-designed (valve and abacus); ours and hand-designed (bottle, which has
/// one demonstration, so its single-demonstration and oracle variants equal ours); with
/// `ours_mdgps` after ours in every task.
pub fn methods(task: Task) -> Vec<MethodSpec> {
    let mut list = vec![MethodSpec {
        method: Method::Ours,
        kind: MethodKind::Trained { variant: None },
    }];
    list.extend(
        VARIANTS
            .iter()
            .filter(|(t, _, _)| *t == task)
            .map(|&(_, method, toml)| MethodSpec {
                method,
                kind: MethodKind::Trained {
                    variant: Some(toml),
                },
            }),
    );
    list.extend(HAND_DESIGNED.iter().filter(|(_, s)| s.task() == task).map(
        |&(method, sequence)| MethodSpec {
            method,
            kind: MethodKind::HandDesigned { sequence },
        },
    ));
    list
}

/// The (method, sequence) of a hand-designed evaluation: `sequence` (the name of any of
/// hand-sim's sequences of the task, read here, where the task is known) wins over `method`;
/// a sequence without a baseline of its own is reported as [`Method::Sequence`]
/// (`hand_designed_<sequence>`).
pub fn resolve_hand_designed(
    task: Task,
    method: Method,
    sequence: Option<&str>,
) -> Result<(Method, Sequence), EvalError> {
    let ours: Vec<&(Method, Sequence)> = HAND_DESIGNED
        .iter()
        .filter(|(_, s)| s.task() == task)
        .collect();
    if let Some(name) = sequence {
        let known = Sequence::of_task(task);
        let Some(&seq) = known.iter().find(|s| s.name() == name) else {
            let names: Vec<&str> = known.iter().map(|s| s.name()).collect();
            return Err(EvalError::Usage(format!(
                "--sequence: task `{task}` has no open-loop sequence `{name}`; expected one of: {}",
                names.join(", ")
            )));
        };
        let method = ours
            .iter()
            .find(|(_, s)| *s == seq)
            .map_or(Method::Sequence(seq.name()), |(m, _)| *m);
        return Ok((method, seq));
    }
    ours.iter()
        .find(|(m, _)| *m == method)
        .map(|&&(m, s)| (m, s))
        .ok_or_else(|| {
            EvalError::Usage(format!(
                "--method: task `{task}` has no hand-designed baseline `{method}`; expected one of: {}",
                ours.iter()
                    .map(|(m, _)| m.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })
}

/// The parsed `eval --method hand_designed...` arguments.
pub struct HandDesignedArgs {
    pub task: Task,
    pub method: Method,
    pub sequence: Option<String>,
    pub settings: EvalSettings,
    /// Report folder (default `runs/eval/<task>_<method>`).
    pub out: Option<PathBuf>,
}

/// The `run` field of a hand-designed baseline's report.
pub fn hand_designed_run(sequence: Sequence) -> String {
    format!("hand-sim scripted open-loop sequence `{sequence}`")
}

/// Evaluates a hand-designed baseline: plays its open-loop sequence from every chosen
/// placement, `samples` times with per-sample seeds (placement jitter and sensor noise vary;
/// the actions do not), and writes `report.json` and `report.md`, and with `--trace` the
/// traces, whose pages ghost the task's shipped demonstrations (a baseline has no run).
pub fn run_hand_designed(args: &HandDesignedArgs) -> Result<EvalReport, EvalError> {
    let task = args.task;
    let (method, sequence) = resolve_hand_designed(task, args.method, args.sequence.as_deref())?;
    let ghosts = if args.settings.trace {
        let preset = gps_run::config::TrainConfig::load(task, None)?;
        crate::eval::ghost_demos(task, &preset.demos.files)?
    } else {
        Vec::new()
    };
    let report = evaluate_hand_designed(task, method, sequence, &args.settings)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs/eval").join(format!("{task}_{method}")));
    write_report(&report, &out, &ghosts)?;
    Ok(report)
}

/// The report of `sequence` on `task`, named `method`; a sequence of another task is a
/// usage error (`task` is the caller's, as for the trained methods, and must be the
/// sequence's).
pub fn evaluate_hand_designed(
    task: Task,
    method: Method,
    sequence: Sequence,
    settings: &EvalSettings,
) -> Result<EvalReport, EvalError> {
    if sequence.task() != task {
        return Err(EvalError::Usage(format!(
            "{method}: the open-loop sequence `{sequence}` is the {}'s, not the {task}'s",
            sequence.task()
        )));
    }
    let policy = sequence.policy().map_err(EvalError::simulator)?;
    let scene = crate::eval::scene_for(task, settings)?;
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
    use std::path::Path;

    #[test]
    fn methods_follow_the_paper() {
        let names = |t| {
            methods(t)
                .iter()
                .map(|m| m.method.name())
                .collect::<Vec<_>>()
        };
        assert_eq!(
            names(Task::Valve),
            [
                "ours",
                "ours_mdgps",
                "single_demo_1",
                "single_demo_2",
                "oracle",
                "ours_dense",
                "hand_designed"
            ]
        );
        assert_eq!(
            names(Task::Abacus),
            [
                "ours",
                "ours_mdgps",
                "single_demo_1",
                "single_demo_2",
                "oracle",
                "hand_designed_1",
                "hand_designed_2"
            ]
        );
        assert_eq!(names(Task::Bottle), ["ours", "ours_mdgps", "hand_designed"]);
    }

    #[test]
    fn variants_are_valid_overrides_with_distinct_demos() {
        for task in Task::ALL {
            let mut singles = Vec::new();
            for (t, method, toml_text) in VARIANTS.iter().filter(|(t, _, _)| *t == task) {
                let dir = tempfile::tempdir().unwrap();
                let path = dir.path().join(format!("{t}_{method}.toml"));
                std::fs::write(&path, toml_text).unwrap();
                let config = gps_run::config::TrainConfig::load(*t, Some(&path)).unwrap();
                assert_eq!(crate::eval::method_of(&config), *method);
                if let gps_run::config::Selection::Single { demo } = config.demos.selection {
                    singles.push(demo);
                    // The paper's single-demo baseline: one controller, at the placement
                    // where its demonstration was recorded (the demo's provenance).
                    let file = &config.demos.files[demo];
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
            if task == Task::Bottle {
                continue;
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
            resolve_hand_designed(Task::Abacus, Method::HandDesignedN(2), None).unwrap(),
            (Method::HandDesignedN(2), Sequence::AbacusMiddle)
        );
        assert_eq!(
            resolve_hand_designed(Task::Valve, Method::HandDesigned, Some("middle")).unwrap(),
            (Method::Sequence("middle"), Sequence::ValveMiddle)
        );
        assert_eq!(
            resolve_hand_designed(Task::Abacus, Method::HandDesigned, Some("index"))
                .unwrap()
                .0,
            Method::HandDesignedN(1)
        );
        let err = resolve_hand_designed(Task::Abacus, Method::HandDesigned, None)
            .unwrap_err()
            .to_string();
        assert!(err.contains("hand_designed_1, hand_designed_2"), "{err}");
        let err = resolve_hand_designed(Task::Bottle, Method::HandDesigned, Some("twist"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("`twist`") && err.contains("grasp"), "{err}");
    }

    /// `evaluate_hand_designed` plays only a sequence of the task it is asked to evaluate.
    #[test]
    fn a_sequence_of_another_task_is_refused() {
        let settings = EvalSettings {
            samples: 1,
            placements: crate::eval::PlacementSet::ALL,
            offsets: None,
            seed: 1,
            trace: false,
            vent: Default::default(),
        };
        let err = evaluate_hand_designed(
            Task::Abacus,
            Method::HandDesigned,
            Sequence::ValveRing,
            &settings,
        )
        .unwrap_err();
        assert!(matches!(err, EvalError::Usage(_)), "{err}");
        assert!(err.to_string().contains("`ring`"), "{err}");
    }
}
