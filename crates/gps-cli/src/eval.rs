//! `gps-cli eval`: run a trained policy from a task's placements, each sample with its own
//! seed (sensor noise and placement jitter), and report the task's success measures.

use lfd_core::{Environment, Split};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::atomic::write_atomic;
use crate::config::Selection;
use crate::error::CliError;
use crate::method::Method;
use crate::policy::{MeanPolicy, PolicySnapshot};
use gps::seeds::{derive, Stream};

/// Which placements to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlacementSet {
    Test,
    Train,
    All,
}

/// The parsed `eval --run DIR` arguments.
pub struct EvalArgs {
    pub task: hand_sim::Task,
    pub run: PathBuf,
    pub samples: usize,
    pub placements: PlacementSet,
    pub out: Option<PathBuf>,
    pub seed: u64,
    /// Also write every rollout's trace (see [`RolloutTrace`]) under `OUT/traces/`.
    pub trace: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleReport {
    pub seed: u64,
    pub measures: BTreeMap<String, f64>,
    /// The rollout's trace, when the evaluation keeps them; never part of the report JSON.
    #[serde(skip)]
    pub trace: Option<RolloutTrace>,
}

/// What one evaluation rollout did, step by step, as `eval --trace` writes it to
/// `traces/<placement>_<sample>.json`: per control step the observed pressures and marker
/// positions the policy acted on (with sensor noise) and the action it sent, and the
/// simulator's own measures of the true final state (the valve's `rotation_deg` signed,
/// anticlockwise from above positive; the abacus beads' displacements signed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RolloutTrace {
    pub placement: String,
    pub sample: usize,
    pub seed: u64,
    pub simulator_measures: BTreeMap<String, f64>,
    pub chamber_names: Vec<String>,
    pub marker_names: Vec<String>,
    pub steps: Vec<TraceStep>,
    /// The simulator's recording of the rollout (every body's pose, the true pressures and
    /// markers per frame) that the trace's HTML page plays; never part of the JSON trace.
    #[serde(skip)]
    pub recording: Option<hand_sim::RolloutRecording>,
}

/// One control step of a [`RolloutTrace`]: the observation at its start and the action.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceStep {
    /// Valve commands per chamber.
    pub action: Vec<f64>,
    /// Observed gauge pressures (kPa) per chamber.
    pub pressures_kpa: Vec<f64>,
    /// Observed marker positions (m, task frame), one triple per marker.
    pub markers_m: Vec<[f64; 3]>,
}

impl RolloutTrace {
    fn new(
        scene: &hand_sim::Scene,
        condition: usize,
        sample_index: usize,
        sample: &lfd_core::Sample,
        simulator_measures: &hand_sim::Measures,
        recording: hand_sim::RolloutRecording,
    ) -> RolloutTrace {
        let layout = scene.layout();
        let block = |kind| layout.block(kind).unwrap_or(0..0);
        let (pressures, markers) = (
            block(lfd_core::BlockKind::Pressures),
            block(lfd_core::BlockKind::MarkerPositions),
        );
        let steps = (0..sample.horizon())
            .map(|t| {
                let state = sample.state(t);
                TraceStep {
                    action: sample.action(t).to_vec(),
                    pressures_kpa: state[pressures.clone()]
                        .iter()
                        .map(|p| p * hand_sim::scene::PRESSURE_UNIT_KPA)
                        .collect(),
                    markers_m: state[markers.clone()]
                        .chunks(3)
                        .map(|c| [c[0], c[1], c[2]])
                        .collect(),
                }
            })
            .collect();
        RolloutTrace {
            placement: scene.conditions()[condition].name.clone(),
            sample: sample_index,
            seed: sample.seed,
            simulator_measures: simulator_measures
                .iter()
                .map(|(k, v)| (k.to_string(), *v))
                .collect(),
            chamber_names: hand_sim::CHAMBER_NAMES
                .iter()
                .map(|n| n.to_string())
                .collect(),
            marker_names: hand_sim::objects::marker_names(scene.task())
                .into_iter()
                .map(String::from)
                .collect(),
            steps,
            recording: Some(recording),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlacementReport {
    pub name: String,
    pub split: Split,
    pub samples: Vec<SampleReport>,
    pub mean: BTreeMap<String, f64>,
    pub std: BTreeMap<String, f64>,
}

/// The report of one method on one task (the JSON form scripts rely on).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub task: hand_sim::Task,
    pub method: Method,
    pub run: String,
    pub placements: Vec<PlacementReport>,
}

/// The reported measures from the simulator's: valve `rotation_deg` and the abacus beads'
/// displacements as absolute values; the bottle's `success` and `height_m` as they are.
fn reported_measures(task: hand_sim::Task, raw: &hand_sim::Measures) -> BTreeMap<String, f64> {
    hand_sim::Measure::of(task)
        .iter()
        .map(|m| m.name())
        .filter_map(|k| {
            raw.get(k).map(|v| {
                let v = if matches!(task, hand_sim::Task::Bottle) {
                    *v
                } else {
                    v.abs()
                };
                (k.to_string(), v)
            })
        })
        .collect()
}

/// Per measure, the mean and the population standard deviation (divisor n) over the samples.
pub fn mean_std(samples: &[SampleReport]) -> (BTreeMap<String, f64>, BTreeMap<String, f64>) {
    let mut mean = BTreeMap::new();
    let mut std = BTreeMap::new();
    let Some(first) = samples.first() else {
        return (mean, std);
    };
    let n = samples.len() as f64;
    for key in first.measures.keys() {
        let m = samples.iter().map(|s| s.measures[key]).sum::<f64>() / n;
        let v = samples
            .iter()
            .map(|s| (s.measures[key] - m).powi(2))
            .sum::<f64>()
            / n;
        mean.insert(key.clone(), m);
        std.insert(key.clone(), v.sqrt());
    }
    (mean, std)
}

/// The method of a training run, from its config's demonstration selection.
pub fn method_of(config: &crate::config::TrainConfig) -> Method {
    match config.demos.selection {
        Selection::MixtureKl => Method::Ours,
        Selection::Oracle { .. } => Method::Oracle,
        Selection::Single { demo } => Method::SingleDemo(demo + 1),
    }
}

/// Runs `gps-cli eval --run DIR`: evaluates a trained run's `policy.json`, and writes
/// `report.json` and `report.md` into the report folder (default `RUN/eval`).
pub fn run(args: &EvalArgs) -> Result<EvalReport, CliError> {
    // The ghosts first: a missing demonstration fails before the rollouts, not after.
    let ghosts = if args.trace {
        let config = crate::train::saved_config(&args.run)?;
        ghost_demos(args.task, &config.demos.files)?
    } else {
        Vec::new()
    };
    let report = evaluate_run(args)?;
    let out = args.out.clone().unwrap_or_else(|| args.run.join("eval"));
    write_report(&report, &out, &ghosts)?;
    Ok(report)
}

/// The demonstrations that `eval --trace`'s HTML pages draw as ghosts: all of `files` (a
/// trained run's configured demonstrations, or for a hand-designed baseline, which has no run,
/// the task's shipped ones), each in its own colour.
///
/// All of them rather than "the tracked one": the correspondence weights that say which
/// demonstration a rollout tracks exist only for training placements, change from step to
/// step, and live only in the run's log, while the default evaluation is at test placements,
/// which have none. Showing every demonstration lets a reader see which one the rollout
/// follows at any placement, trained or not, and for the baselines alike.
pub fn ghost_demos(
    task: hand_sim::Task,
    files: &[String],
) -> Result<Vec<lfd_core::Demo>, CliError> {
    let scene =
        hand_sim::Scene::new(task, hand_sim::HandParams::default()).map_err(CliError::simulator)?;
    crate::demos::load_demos(files, task, scene.layout(), scene.horizon())
}

/// The report of a trained run's `policy.json` (method name from its saved config).
pub fn evaluate_run(args: &EvalArgs) -> Result<EvalReport, CliError> {
    let config = crate::train::saved_config(&args.run)?;
    if config.task != args.task {
        return Err(CliError::file(
            args.run.join("config.toml"),
            format!(
                "the run was trained on task `{}`, not `{}`",
                config.task, args.task
            ),
        ));
    }
    let policy_path = args.run.join("policy.json");
    let bytes = std::fs::read(&policy_path)
        .map_err(|e| CliError::file(&policy_path, format!("no trained policy: {e}")))?;
    let policy: PolicySnapshot =
        serde_json::from_slice(&bytes).map_err(|e| CliError::file(&policy_path, e))?;
    policy
        .validate()
        .map_err(|e| CliError::file(&policy_path, e))?;
    let scene = hand_sim::Scene::new(args.task, hand_sim::HandParams::default())
        .map_err(CliError::simulator)?;
    if policy.state_dim != scene.layout().state_dim()
        || policy.action_dim != scene.layout().action_dim()
    {
        return Err(CliError::file(
            &policy_path,
            "the policy's state or action size does not match the task",
        ));
    }
    evaluate(
        &scene,
        &MeanPolicy(&policy),
        method_of(&config),
        &args.run.display().to_string(),
        &EvalSettings {
            samples: args.samples,
            placements: args.placements,
            seed: args.seed,
            trace: args.trace,
        },
    )
}

/// How an evaluation samples: per placement `samples` rollouts with seeds derived from `seed`.
#[derive(Debug, Clone, Copy)]
pub struct EvalSettings {
    pub samples: usize,
    pub placements: PlacementSet,
    pub seed: u64,
    /// Keep every rollout's [`RolloutTrace`] in its sample report.
    pub trace: bool,
}

/// The condition indices of `scene` in `set`, or an error naming the task when there are none.
pub fn chosen_conditions(
    scene: &hand_sim::Scene,
    set: PlacementSet,
) -> Result<Vec<usize>, CliError> {
    let chosen: Vec<usize> = scene
        .conditions()
        .iter()
        .enumerate()
        .filter(|(_, c)| match set {
            PlacementSet::All => true,
            PlacementSet::Test => c.split == Split::Test,
            PlacementSet::Train => c.split == Split::Train,
        })
        .map(|(i, _)| i)
        .collect();
    if chosen.is_empty() {
        return Err(CliError::Usage(format!(
            "task `{}` has no {set:?} placements (try --placements all)",
            scene.task().name()
        )));
    }
    Ok(chosen)
}

/// Runs `policy` from every chosen placement of `scene`, `settings.samples` times each; sample
/// n at condition c uses the seed derived from (seed, evaluation stream, c, n), so a method's
/// samples at a placement share seeds with every other method's (paired comparisons), and
/// the parallel run equals a serial one.
pub fn evaluate(
    scene: &hand_sim::Scene,
    policy: &dyn lfd_core::Policy,
    method: Method,
    run: &str,
    settings: &EvalSettings,
) -> Result<EvalReport, CliError> {
    if settings.samples == 0 {
        return Err(CliError::Usage("--samples: expected at least 1".into()));
    }
    let task = scene.task();
    let chosen = chosen_conditions(scene, settings.placements)?;
    let jobs: Vec<(usize, usize)> = chosen
        .iter()
        .flat_map(|&c| (0..settings.samples).map(move |n| (c, n)))
        .collect();
    let results: Vec<Result<SampleReport, CliError>> = jobs
        .par_iter()
        .map(|&(c, n)| {
            let seed = derive(settings.seed, Stream::Evaluation, c as u64, n as u64, 0);
            let sim = CliError::simulator;
            // Recording draws no randomness: a traced rollout equals an untraced one.
            let (sample, recording, raw) = if settings.trace {
                let (s, r, m) = scene.rollout_recorded(c, policy, seed).map_err(sim)?;
                (s, Some(r), m)
            } else {
                let (s, m) = scene.rollout_measured(c, policy, seed).map_err(sim)?;
                (s, None, m)
            };
            Ok(SampleReport {
                seed,
                measures: reported_measures(task, &raw),
                trace: recording.map(|r| RolloutTrace::new(scene, c, n, &sample, &raw, r)),
            })
        })
        .collect();
    let mut per_condition: BTreeMap<usize, Vec<SampleReport>> = BTreeMap::new();
    for (&(c, _), r) in jobs.iter().zip(results) {
        per_condition.entry(c).or_default().push(r?);
    }
    let placements = chosen
        .iter()
        .map(|&c| {
            let samples = per_condition.remove(&c).unwrap_or_default();
            let (mean, std) = mean_std(&samples);
            PlacementReport {
                name: scene.conditions()[c].name.clone(),
                split: scene.conditions()[c].split,
                samples,
                mean,
                std,
            }
        })
        .collect();
    Ok(EvalReport {
        task,
        method,
        run: run.to_string(),
        placements,
    })
}

/// Writes `report.json` and `report.md` of `report` into the folder `out` (created if needed),
/// and the samples' traces, if kept, as `out/traces/<placement>_<sample>.json` and `.html`
/// (the page of [`crate::trace_html`], with `ghosts` drawn as ghosts).
pub fn write_report(
    report: &EvalReport,
    out: &Path,
    ghosts: &[lfd_core::Demo],
) -> Result<(), CliError> {
    std::fs::create_dir_all(out).map_err(|e| CliError::file(out, format!("cannot create: {e}")))?;
    let traces: Vec<&RolloutTrace> = report
        .placements
        .iter()
        .flat_map(|p| p.samples.iter().filter_map(|s| s.trace.as_ref()))
        .collect();
    if !traces.is_empty() {
        write_traces(report, &traces, &out.join("traces"), ghosts)?;
    }
    let json =
        serde_json::to_vec_pretty(report).map_err(CliError::json("the evaluation report"))?;
    write_atomic(&out.join("report.json"), &json)?;
    write_atomic(&out.join("report.md"), markdown(report).as_bytes())
}

/// Writes each trace's JSON file and, when it holds its recording, its HTML page into `dir`.
fn write_traces(
    report: &EvalReport,
    traces: &[&RolloutTrace],
    dir: &Path,
    ghosts: &[lfd_core::Demo],
) -> Result<(), CliError> {
    std::fs::create_dir_all(dir).map_err(|e| CliError::file(dir, format!("cannot create: {e}")))?;
    for trace in traces {
        let stem = format!("{}_{}", trace.placement, trace.sample);
        let json = serde_json::to_vec(trace).map_err(CliError::json("a trace"))?;
        write_atomic(&dir.join(format!("{stem}.json")), &json)?;
        if let Some(recording) = &trace.recording {
            let page = crate::trace_html::render(&crate::trace_html::Page {
                task: report.task.name(),
                method: &report.method.name(),
                trace,
                recording,
                ghosts,
            })?;
            write_atomic(&dir.join(format!("{stem}.html")), page.as_bytes())?;
        }
    }
    Ok(())
}

/// The report as a Markdown table: one row per placement, mean ± std of each measure.
pub fn markdown(report: &EvalReport) -> String {
    let keys: Vec<String> = report
        .placements
        .first()
        .map(|p| p.mean.keys().cloned().collect())
        .unwrap_or_default();
    let mut s = format!(
        "# {} on {} ({})\n\n| placement | split | {} |\n|---|---|{}\n",
        report.method,
        report.task,
        report.run,
        keys.join(" | "),
        "---|".repeat(keys.len())
    );
    for p in &report.placements {
        let cells: Vec<String> = keys
            .iter()
            .map(|k| format!("{:.2} ± {:.2}", p.mean[k], p.std[k]))
            .collect();
        s.push_str(&format!(
            "| {} | {} | {} |\n",
            p.name,
            if p.split == Split::Train {
                "train"
            } else {
                "test"
            },
            cells.join(" | ")
        ));
    }
    s
}
