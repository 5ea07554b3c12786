//! `gps-cli eval`: run a trained policy from a task's placements, each sample with its own
//! seed (sensor noise and placement jitter), and report the task's success measures.

use hand_sim::Measure;
use lfd_core::{Environment, Split};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::EvalError;
pub use crate::generalization::Offsets;
use crate::method::Method;
use crate::report::{
    mean_std, reported_measures, EvalReport, PlacementReport, RolloutTrace, SampleReport,
};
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
    let scene = hand_sim::Scene::new(task, hand_sim::HandParams::default())
        .map_err(EvalError::simulator)?;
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
        .map_err(|source| EvalError::io(&policy_path, "no trained policy", source))?;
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
            .map_err(|source| EvalError::Offsets { source }),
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
    std::fs::create_dir_all(out).map_err(|source| EvalError::io(out, "cannot create", source))?;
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
    std::fs::create_dir_all(dir).map_err(|source| EvalError::io(dir, "cannot create", source))?;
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
    let keys: Vec<Measure> = report
        .placements
        .first()
        .map(|p| p.mean.keys().copied().collect())
        .unwrap_or_default();
    let names: Vec<&str> = keys.iter().map(|k| k.name()).collect();
    let mut s = format!(
        "# {} on {} ({})\n\n| placement | split | {} |\n|---|---|{}\n",
        report.method,
        report.task,
        report.run,
        names.join(" | "),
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
