//! `gps-cli eval`: run a trained policy from a task's placements, each sample with its own
//! seed (sensor noise and placement jitter), and report the task's success measures.

use lfd_core::{Environment, Split};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

use crate::atomic::write_atomic;
use crate::config::Selection;
use crate::error::CliError;
use crate::policy::{MeanPolicy, PolicySnapshot};
use crate::train::seeds::{derive, Stream};

/// Which placements to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlacementSet {
    Test,
    Train,
    All,
}

pub struct EvalArgs {
    pub task: String,
    pub run: PathBuf,
    pub samples: usize,
    pub placements: PlacementSet,
    pub out: Option<PathBuf>,
    pub seed: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleReport {
    pub seed: u64,
    pub measures: BTreeMap<String, f64>,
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
    pub task: String,
    pub method: String,
    pub run: String,
    pub placements: Vec<PlacementReport>,
}

/// The reported measures from the simulator's: valve `rotation_deg` and the abacus beads'
/// displacements as absolute values; the bottle's `success` and `height_m` as they are.
fn reported_measures(task: hand_sim::Task, raw: &hand_sim::Measures) -> BTreeMap<String, f64> {
    let keys: &[&str] = match task {
        hand_sim::Task::Valve => &["rotation_deg"],
        hand_sim::Task::Abacus => &["yellow_cm", "orange_cm", "red_cm"],
        hand_sim::Task::Bottle => &["success", "height_m"],
    };
    keys.iter()
        .filter_map(|k| {
            raw.get(*k).map(|v| {
                let v = if matches!(task, hand_sim::Task::Bottle) { *v } else { v.abs() };
                (k.to_string(), v)
            })
        })
        .collect()
}

fn mean_std(samples: &[SampleReport]) -> (BTreeMap<String, f64>, BTreeMap<String, f64>) {
    let mut mean = BTreeMap::new();
    let mut std = BTreeMap::new();
    let Some(first) = samples.first() else {
        return (mean, std);
    };
    let n = samples.len() as f64;
    for key in first.measures.keys() {
        let m = samples.iter().map(|s| s.measures[key]).sum::<f64>() / n;
        let v = samples.iter().map(|s| (s.measures[key] - m).powi(2)).sum::<f64>() / n;
        mean.insert(key.clone(), m);
        std.insert(key.clone(), v.sqrt());
    }
    (mean, std)
}

/// The method name of a training run, from its config.
fn method_name(config: &crate::config::TrainConfig) -> String {
    match config.demos.selection {
        Selection::MixtureKl => "ours".into(),
        Selection::Oracle => "oracle".into(),
        Selection::Single => format!("single_demo_{}", config.demos.single_demo + 1),
    }
}

/// Runs `gps-cli eval` and writes `report.json` and `report.md` into the report folder.
pub fn run(args: &EvalArgs) -> Result<EvalReport, CliError> {
    if args.samples == 0 {
        return Err(CliError::Usage("--samples: expected at least 1".into()));
    }
    let config = crate::train::saved_config(&args.run)?;
    if config.task != args.task {
        return Err(CliError::file(
            args.run.join("config.toml"),
            format!("the run was trained on task `{}`, not `{}`", config.task, args.task),
        ));
    }
    let policy_path = args.run.join("policy.json");
    let bytes = std::fs::read(&policy_path).map_err(|e| CliError::file(&policy_path, format!("no trained policy: {e}")))?;
    let policy: PolicySnapshot = serde_json::from_slice(&bytes).map_err(|e| CliError::file(&policy_path, e))?;
    policy.validate().map_err(|e| CliError::file(&policy_path, e))?;
    let task = hand_sim::Task::from_name(&args.task).map_err(|e| CliError::Usage(e.to_string()))?;
    let scene = hand_sim::Scene::new(task, hand_sim::HandParams::default())
        .map_err(|e| CliError::Simulator(e.to_string()))?;
    if policy.state_dim != scene.layout().state_dim() || policy.action_dim != scene.layout().action_dim() {
        return Err(CliError::file(&policy_path, "the policy's state or action size does not match the task"));
    }
    let chosen: Vec<usize> = scene
        .conditions()
        .iter()
        .enumerate()
        .filter(|(_, c)| match args.placements {
            PlacementSet::All => true,
            PlacementSet::Test => c.split == Split::Test,
            PlacementSet::Train => c.split == Split::Train,
        })
        .map(|(i, _)| i)
        .collect();
    if chosen.is_empty() {
        return Err(CliError::Usage(format!(
            "task `{}` has no {:?} placements (try --placements all)",
            args.task, args.placements
        )));
    }
    let jobs: Vec<(usize, usize)> = chosen
        .iter()
        .flat_map(|&c| (0..args.samples).map(move |n| (c, n)))
        .collect();
    let mean_policy = MeanPolicy(&policy);
    let results: Vec<Result<SampleReport, CliError>> = jobs
        .par_iter()
        .map(|&(c, n)| {
            let seed = derive(args.seed, Stream::Evaluation, c as u64, n as u64, 0);
            let (_, raw) = scene
                .rollout_measured(c, &mean_policy, seed)
                .map_err(|e| CliError::Simulator(e.to_string()))?;
            Ok(SampleReport {
                seed,
                measures: reported_measures(task, &raw),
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
    let report = EvalReport {
        task: args.task.clone(),
        method: method_name(&config),
        run: args.run.display().to_string(),
        placements,
    };
    let out = args.out.clone().unwrap_or_else(|| args.run.join("eval"));
    std::fs::create_dir_all(&out).map_err(|e| CliError::file(&out, format!("cannot create: {e}")))?;
    let json = serde_json::to_vec_pretty(&report).map_err(|e| CliError::Usage(e.to_string()))?;
    write_atomic(&out.join("report.json"), &json)?;
    write_atomic(&out.join("report.md"), markdown(&report).as_bytes())?;
    Ok(report)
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
            if p.split == Split::Train { "train" } else { "test" },
            cells.join(" | ")
        ));
    }
    s
}
