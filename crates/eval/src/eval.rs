//! `gps-cli eval`: run a trained policy from a task's placements, each sample with its own
//! seed (sensor noise and placement jitter), and report the task's success measures.

use lfd_core::{Environment, Split};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::EvalError;
pub use crate::generalization::Offsets;
use crate::method::Method;
use gps::seeds::{derive, Stream};
use gps_policy::{MeanPolicy, PolicySnapshot};
use gps_run::atomic::write_atomic;
use gps_run::config::Selection;

/// Which of a scene's own placements to evaluate: a set of its fixed splits, written
/// `train`, `extra_train`, `validation`, `test`, `all` or a comma list of them
/// (`train,validation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlacementSet {
    train: bool,
    extra_train: bool,
    validation: bool,
    test: bool,
}

impl PlacementSet {
    /// Every fixed split: training, extra training, validation and test placements.
    pub const ALL: PlacementSet = PlacementSet {
        train: true,
        extra_train: true,
        validation: true,
        test: true,
    };
    /// The placements settings are chosen on: training (the paper's and the extra ones) and
    /// validation.
    pub const SELECTION: PlacementSet = PlacementSet {
        train: true,
        extra_train: true,
        validation: true,
        test: false,
    };

    /// Whether placements of `split` are in the set (never the generalization curve's
    /// `offset` placements, which `--offsets` makes).
    pub fn contains(self, split: Split) -> bool {
        match split {
            Split::Train => self.train,
            Split::ExtraTrain => self.extra_train,
            Split::Validation => self.validation,
            Split::Test => self.test,
            Split::Offset => false,
        }
    }

    /// The set's splits, in report order.
    pub fn splits(self) -> Vec<Split> {
        Split::FIXED
            .into_iter()
            .filter(|&s| self.contains(s))
            .collect()
    }
}

impl std::str::FromStr for PlacementSet {
    type Err = String;

    fn from_str(text: &str) -> Result<PlacementSet, String> {
        let mut set = PlacementSet {
            train: false,
            extra_train: false,
            validation: false,
            test: false,
        };
        for word in text.split(',').map(str::trim) {
            match word {
                "all" => set = PlacementSet::ALL,
                "train" => set.train = true,
                "extra_train" => set.extra_train = true,
                "validation" => set.validation = true,
                "test" => set.test = true,
                _ => {
                    return Err(format!(
                        "unknown placement split `{word}`: expected train, extra_train, \
                         validation, test, all or a comma list of them (e.g. train,validation)"
                    ))
                }
            }
        }
        Ok(set)
    }
}

impl std::fmt::Display for PlacementSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let names: Vec<&str> = self.splits().into_iter().map(Split::name).collect();
        f.write_str(&names.join(","))
    }
}

/// The parsed `eval --run DIR` arguments.
pub struct EvalArgs {
    pub task: hand_sim::Task,
    pub run: PathBuf,
    pub out: Option<PathBuf>,
    pub settings: EvalSettings,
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

/// The method of a training run, from its config's demonstration selection and, for the
/// paper's selection, its algorithm (MDGPS: `ours_mdgps`) and whether it trains at any extra
/// training placement (`ours_dense`); the baselines keep their names under either algorithm.
pub fn method_of(config: &gps_run::config::TrainConfig) -> Method {
    let mdgps = !config.algorithm.is_default();
    let extra = hand_sim::scene::placements(config.task)
        .into_iter()
        .any(|p| p.split == Split::ExtraTrain && config.conditions.contains(&p.name));
    match config.demos.selection {
        Selection::MixtureKl if mdgps => Method::OursMdgps,
        Selection::MixtureKl if extra => Method::OursDense,
        Selection::MixtureKl => Method::Ours,
        Selection::Oracle { .. } => Method::Oracle,
        Selection::Single { demo } => Method::SingleDemo(demo + 1),
    }
}

/// Runs `gps-cli eval --run DIR`: evaluates a trained run's `policy.json`, and writes
/// `report.json` and `report.md` into the report folder (default `RUN/eval`).
pub fn run(args: &EvalArgs) -> Result<EvalReport, EvalError> {
    // The ghosts first: a missing demonstration fails before the rollouts, not after.
    let ghosts = if args.settings.trace {
        let config = gps_run::train::saved_config(&args.run)?;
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
) -> Result<Vec<lfd_core::Demo>, EvalError> {
    let scene =
        hand_sim::Scene::new(task, hand_sim::HandParams::default()).map_err(EvalError::simulator)?;
    Ok(gps_run::demos::load_demos(
        files,
        task,
        scene.layout(),
        scene.horizon(),
    )?)
}

/// The report of a trained run's `policy.json` (method name from its saved config).
pub fn evaluate_run(args: &EvalArgs) -> Result<EvalReport, EvalError> {
    let scene = scene_for(args.task, &args.settings)?;
    let (config, policy) = load_run_policy(args.task, &args.run, &scene)?;
    evaluate(
        &scene,
        &MeanPolicy(&policy),
        method_of(&config),
        &args.run.display().to_string(),
        &args.settings,
    )
}

/// A trained run's saved config and `policy.json`, checked against `task` and against the
/// state and action sizes of `scene`; an error names the file.
pub fn load_run_policy(
    task: hand_sim::Task,
    run: &Path,
    scene: &hand_sim::Scene,
) -> Result<(gps_run::config::TrainConfig, PolicySnapshot), EvalError> {
    let config = gps_run::train::saved_config(run)?;
    if config.task != task {
        return Err(EvalError::file(
            run.join("config.toml"),
            format!(
                "the run was trained on task `{}`, not `{}`",
                config.task, task
            ),
        ));
    }
    let policy_path = run.join("policy.json");
    let bytes = std::fs::read(&policy_path)
        .map_err(|e| EvalError::file(&policy_path, format!("no trained policy: {e}")))?;
    let policy: PolicySnapshot =
        serde_json::from_slice(&bytes).map_err(|e| EvalError::file(&policy_path, e))?;
    policy
        .validate()
        .map_err(|e| EvalError::file(&policy_path, e))?;
    if policy.state_dim != scene.layout().state_dim()
        || policy.action_dim != scene.layout().action_dim()
    {
        return Err(EvalError::file(
            &policy_path,
            "the policy's state or action size does not match the task",
        ));
    }
    Ok((config, policy))
}

/// How an evaluation samples: per placement `samples` rollouts with seeds derived from `seed`.
#[derive(Debug, Clone)]
pub struct EvalSettings {
    pub samples: usize,
    /// The scene's own placements to evaluate, unless `offsets` is given.
    pub placements: PlacementSet,
    /// The generalization curve's placements instead of the scene's own.
    pub offsets: Option<Offsets>,
    pub seed: u64,
    /// Keep every rollout's [`RolloutTrace`] in its sample report.
    pub trace: bool,
    /// A diagnostic: these chambers are vented (see [`Vented`]) whatever the policy says.
    pub vent: VentedChambers,
}

/// `--vent`: chamber indices, from a comma list of chamber names (`little,ring`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct VentedChambers(pub Vec<usize>);

impl std::str::FromStr for VentedChambers {
    type Err = String;

    fn from_str(text: &str) -> Result<VentedChambers, String> {
        let names = hand_sim::CHAMBER_NAMES;
        let mut chambers = Vec::new();
        for word in text.split(',').map(str::trim) {
            let c = names.iter().position(|n| *n == word).ok_or_else(|| {
                format!(
                    "unknown chamber `{word}`: expected a comma list of {}",
                    names.join(", ")
                )
            })?;
            if !chambers.contains(&c) {
                chambers.push(c);
            }
        }
        chambers.sort_unstable();
        Ok(VentedChambers(chambers))
    }
}

impl std::fmt::Display for VentedChambers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let names: Vec<&str> = self.0.iter().map(|&c| hand_sim::CHAMBER_NAMES[c]).collect();
        f.write_str(&names.join(","))
    }
}

/// A policy whose commands to some chambers are replaced by full deflation (the scripted
/// sequences' valve command, -[`hand_sim::scripted::OPEN`]): the causal test of whether a
/// chamber the policy inflates is what makes it fail (`eval --vent little`).
pub struct Vented<'a> {
    pub inner: &'a dyn lfd_core::Policy,
    pub chambers: &'a [usize],
}

impl lfd_core::Policy for Vented<'_> {
    fn act(&self, t: usize, state: &[f64], noise: &[f64], action: &mut [f64]) {
        self.inner.act(t, state, noise, action);
        for &c in self.chambers {
            action[c] = -hand_sim::scripted::OPEN;
        }
    }
}

/// The scene an evaluation runs on: the task's own placements, or with `settings.offsets`
/// the generalization curve's (the abacus, which has no placement axis, gets an error).
pub fn scene_for(
    task: hand_sim::Task,
    settings: &EvalSettings,
) -> Result<hand_sim::Scene, EvalError> {
    let params = hand_sim::HandParams::default();
    match &settings.offsets {
        None => hand_sim::Scene::new(task, params).map_err(EvalError::simulator),
        Some(offsets) => hand_sim::Scene::at_offsets(task, params, &offsets.metres())
            .map_err(|e| EvalError::Usage(format!("--offsets: {e}"))),
    }
}

/// The condition indices of `scene` in `set` (every placement of a generalization curve's
/// scene, whose placements are all of split `offset`), or an error naming the task when there
/// are none.
pub fn chosen_conditions(
    scene: &hand_sim::Scene,
    set: PlacementSet,
) -> Result<Vec<usize>, EvalError> {
    let chosen: Vec<usize> = scene
        .conditions()
        .iter()
        .enumerate()
        .filter(|(_, c)| set.contains(c.split) || c.split == Split::Offset)
        .map(|(i, _)| i)
        .collect();
    if chosen.is_empty() {
        return Err(EvalError::Usage(format!(
            "--placements {set}: task `{}` has no such placements (its splits: {})",
            scene.task().name(),
            scene_splits(scene)
        )));
    }
    Ok(chosen)
}

/// The splits `scene`'s placements belong to, comma-separated in report order.
fn scene_splits(scene: &hand_sim::Scene) -> String {
    let mut splits: Vec<Split> = scene.conditions().iter().map(|c| c.split).collect();
    splits.sort();
    splits.dedup();
    let names: Vec<&str> = splits.into_iter().map(Split::name).collect();
    names.join(", ")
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
) -> Result<EvalReport, EvalError> {
    let chosen = chosen_conditions(scene, settings.placements)?;
    evaluate_conditions(scene, policy, method, run, settings, &chosen)
}

/// [`evaluate`] at the conditions `chosen` of `scene` (indices into its conditions), in
/// that order, whatever `settings.placements` says.
pub fn evaluate_conditions(
    scene: &hand_sim::Scene,
    policy: &dyn lfd_core::Policy,
    method: Method,
    run: &str,
    settings: &EvalSettings,
    chosen: &[usize],
) -> Result<EvalReport, EvalError> {
    if settings.samples == 0 {
        return Err(EvalError::Usage("--samples: expected at least 1".into()));
    }
    let task = scene.task();
    let vented = Vented {
        inner: policy,
        chambers: &settings.vent.0,
    };
    let (policy, run) = if settings.vent.0.is_empty() {
        (policy, run.to_string())
    } else {
        let run = format!("{run} (chambers vented: {})", settings.vent);
        (&vented as &dyn lfd_core::Policy, run)
    };
    let jobs: Vec<(usize, usize)> = chosen
        .iter()
        .flat_map(|&c| (0..settings.samples).map(move |n| (c, n)))
        .collect();
    let results: Vec<Result<SampleReport, EvalError>> = jobs
        .par_iter()
        .map(|&(c, n)| {
            let seed = derive(settings.seed, Stream::Evaluation, c as u64, n as u64, 0);
            let sim = EvalError::simulator;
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
        run,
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
) -> Result<(), EvalError> {
    std::fs::create_dir_all(out).map_err(|e| EvalError::file(out, format!("cannot create: {e}")))?;
    let traces: Vec<&RolloutTrace> = report
        .placements
        .iter()
        .flat_map(|p| p.samples.iter().filter_map(|s| s.trace.as_ref()))
        .collect();
    if !traces.is_empty() {
        write_traces(report, &traces, &out.join("traces"), ghosts)?;
    }
    if report.placements.iter().any(|p| p.split == Split::Offset) {
        if let Some(measure) = crate::generalization::curve_measure(report.task) {
            let method = report.method.name();
            let series = crate::generalization::series(&method, &[report], measure);
            let title = format!("{}: {method} along the placement axis", report.task);
            crate::generalization::write_curve(
                &out.join("generalization.svg"),
                report.task,
                &title,
                &[series],
            )?;
        }
    }
    let json =
        serde_json::to_vec_pretty(report).map_err(EvalError::json("the evaluation report"))?;
    write_atomic(&out.join("report.json"), &json)?;
    Ok(write_atomic(
        &out.join("report.md"),
        markdown(report).as_bytes(),
    )?)
}

/// Writes each trace's JSON file and, when it holds its recording, its HTML page into `dir`.
fn write_traces(
    report: &EvalReport,
    traces: &[&RolloutTrace],
    dir: &Path,
    ghosts: &[lfd_core::Demo],
) -> Result<(), EvalError> {
    std::fs::create_dir_all(dir).map_err(|e| EvalError::file(dir, format!("cannot create: {e}")))?;
    for trace in traces {
        let stem = format!("{}_{}", trace.placement, trace.sample);
        let json = serde_json::to_vec(trace).map_err(EvalError::json("a trace"))?;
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
            p.split,
            cells.join(" | ")
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placement_sets_parse_splits_and_comma_lists() {
        let set: PlacementSet = "train,extra_train,validation".parse().unwrap();
        assert_eq!(set, PlacementSet::SELECTION);
        assert!(set.contains(Split::Validation) && !set.contains(Split::Test));
        let paper: PlacementSet = "validation, train".parse().unwrap();
        assert!(paper.contains(Split::Train) && !paper.contains(Split::ExtraTrain));
        assert_eq!("all".parse::<PlacementSet>().unwrap(), PlacementSet::ALL);
        assert_eq!(
            PlacementSet::ALL.to_string(),
            "train,extra_train,validation,test"
        );
        let test: PlacementSet = "test".parse().unwrap();
        assert_eq!(test.splits(), [Split::Test]);
        assert!(!PlacementSet::ALL.contains(Split::Offset));
        let e = "train,tset".parse::<PlacementSet>().unwrap_err();
        assert!(e.contains("`tset`") && e.contains("validation"), "{e}");
    }

    struct Inflate;
    impl lfd_core::Policy for Inflate {
        fn act(&self, _t: usize, _x: &[f64], _noise: &[f64], u: &mut [f64]) {
            u.fill(1.0);
        }
    }

    #[test]
    fn vented_chambers_are_deflated_whatever_the_policy_says() {
        let chambers: VentedChambers = "little,index,little".parse().unwrap();
        assert_eq!(chambers.0, [0, 3]);
        assert_eq!(chambers.to_string(), "index,little");
        assert!("pinky"
            .parse::<VentedChambers>()
            .unwrap_err()
            .contains("thumb_base"));
        let vented = Vented {
            inner: &Inflate,
            chambers: &chambers.0,
        };
        let mut u = [0.0; 7];
        lfd_core::Policy::act(&vented, 0, &[], &[], &mut u);
        let open = hand_sim::scripted::OPEN;
        assert_eq!(u, [-open, 1.0, 1.0, -open, 1.0, 1.0, 1.0]);
    }
}
