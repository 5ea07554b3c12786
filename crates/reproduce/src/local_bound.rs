//! The upper bound per placement (`gps-cli reproduce --local-bound`, issue 29): at every
//! validation and test placement of the valve and the bottle, a local controller trained at
//! that placement itself, by the paper's method with that one training condition (the
//! mixture-KL selection then picks the demonstration that fits there), evaluated at the same
//! placement.
//!
//! It answers whether a placement can be solved at all by this hand and this trajectory
//! optimiser, so that a failure of the distilled policy there reads either as a failure to
//! generalize (the bound succeeds) or as an infeasible placement (the bound fails too). It is
//! a row of its own, never a method: no claim uses it and no setting is chosen by it.
//!
//! Each job trains `ours` with `conditions = ["<placement>"]` and evaluates, at that placement
//! only and with the same evaluation seeds as every method: the final controller without its
//! exploration noise, u = K_t x_t + k_t ([`lfd_core::NoiseFreeController`], the bound), and
//! the policy distilled from it (how much the regression loses at its own training
//! placement). The jobs run as a sweep's grid points do (pool, Slurm, resume), one point per
//! placement.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use lfd_core::{Environment as _, Split};

use crate::error::ReproduceError;
use crate::plan::{GridPoint, Plan};
use crate::summary::{BoundRow, ReproduceSummary};
use gps_eval::eval::EvalSettings;
use gps_eval::method::Method;
use gps_eval::report::EvalReport;
use gps_eval::stats::{seed_sample_bootstrap, Interval};

/// The splits whose placements get a bound: the held-out ones.
const BOUND_SPLITS: [Split; 2] = [Split::Validation, Split::Test];

/// The grid points of a local-bound study of `tasks`: one per validation and test placement,
/// in the scene's order, each training the preset (with `quick_overlay` on top, if given) at
/// that placement alone. A task without such placements (the abacus) is an error.
pub fn points(
    tasks: &[hand_sim::Task],
    quick_overlay: Option<&str>,
) -> Result<Vec<GridPoint>, ReproduceError> {
    let mut points = Vec::new();
    for &task in tasks {
        let held_out: Vec<String> = hand_sim::scene::placements(task)
            .into_iter()
            .filter(|p| BOUND_SPLITS.contains(&p.split))
            .map(|p| p.name)
            .collect();
        if held_out.is_empty() {
            return Err(ReproduceError::Usage(format!(
                "--local-bound --tasks: task `{}` has no validation or test placements to bound \
                 (expected valve or bottle)",
                task.name()
            )));
        }
        for placement in held_out {
            let conditions = format!("local_bound = true\nconditions = [\"{placement}\"]\n");
            let mut config = gps_run::config::parse_table(&conditions, "the local-bound overlay")?;
            if let Some(quick) = quick_overlay {
                gps_run::config::merge(
                    &mut config,
                    gps_run::config::parse_table(quick, "the quick overlay")?,
                );
            }
            let config = toml::to_string(&config).map_err(|source| ReproduceError::Overlay {
                file: "the local-bound overlay".into(),
                source,
            })?;
            points.push(GridPoint {
                name: format!("{}_local_bound_{placement}", task.name()),
                task,
                method: Method::Ours,
                settings: BTreeMap::from([("conditions".into(), format!("[\"{placement}\"]"))]),
                config,
                bound_at: Some(placement),
            });
        }
    }
    Ok(points)
}

/// Whether `plan` is a local-bound study.
pub fn is_local_bound(plan: &Plan) -> bool {
    plan.points.iter().any(|p| p.bound_at.is_some())
}

/// The two evaluations of a local-bound job at its placement `placement`: the run's final
/// controller without noise (the bound) and its distilled policy.
pub struct BoundReports {
    pub controller: EvalReport,
    pub policy: EvalReport,
}

/// Evaluates the run in `run_dir` (trained at `placement` alone) at `placement`.
pub fn evaluate(
    task: hand_sim::Task,
    run_dir: &Path,
    placement: &str,
    settings: &EvalSettings,
) -> Result<BoundReports, ReproduceError> {
    let state = gps_run::train::state::TrainState::load_latest(run_dir)?.ok_or_else(|| {
        ReproduceError::file(
            run_dir,
            "holds no training checkpoint to take the controller from",
        )
    })?;
    let condition = state
        .conditions
        .iter()
        .find(|c| c.name == placement)
        .ok_or_else(|| {
            ReproduceError::file(
                gps_run::train::state::checkpoint_path(run_dir, state.completed_iterations),
                format!("has no controller trained at placement `{placement}`"),
            )
        })?;
    let scene = gps_eval::eval::scene_for(task, settings)?;
    let index = scene
        .conditions()
        .iter()
        .position(|c| c.name == placement)
        .ok_or_else(|| {
            ReproduceError::Usage(format!(
                "task `{}` has no placement `{placement}`",
                task.name()
            ))
        })?;
    let run = run_dir.display().to_string();
    let controller = gps_eval::eval::evaluate_conditions(
        &scene,
        &lfd_core::NoiseFreeController(&condition.controller),
        Method::Ours,
        &format!("{run} (noise-free controller at {placement})"),
        settings,
        &[index],
    )?;
    let (_, policy) = gps_eval::eval::load_run_policy(task, run_dir, &scene)?;
    let policy = gps_eval::eval::evaluate_conditions(
        &scene,
        &gps_policy::MeanPolicy(&policy),
        Method::Ours,
        &run,
        settings,
        &[index],
    )?;
    Ok(BoundReports { controller, policy })
}

/// The task measure a bound is read in (what the claims use): the valve's |rotation| in
/// degrees, the bottle's success (1 held, 0 not); the abacus has no bound.
fn measure(task: hand_sim::Task, measures: &hand_sim::Measures) -> Option<f64> {
    use hand_sim::Measure;
    match task {
        hand_sim::Task::Valve => measures.get(&Measure::RotationDeg).map(|r| r.abs()),
        hand_sim::Task::Bottle => measures.get(&Measure::Success).copied(),
        hand_sim::Task::Abacus => None,
    }
}

/// Per seed the measure of every sample of `report`'s placements.
fn samples_of(report: &EvalReport) -> Vec<f64> {
    report
        .placements
        .iter()
        .flat_map(|p| &p.samples)
        .filter_map(|s| measure(report.task, &s.measures))
        .collect()
}

/// The rows of a local-bound study from its finished jobs: (seed, point name, controller
/// report, policy report).
pub fn rows(plan: &Plan, finished: &[(u64, &str, &EvalReport, &EvalReport)]) -> Vec<BoundRow> {
    plan.points
        .iter()
        .filter_map(|point| {
            let placement = point.bound_at.clone()?;
            let mine: Vec<_> = finished.iter().filter(|f| f.1 == point.name).collect();
            let controller: Vec<Vec<f64>> = mine.iter().map(|f| samples_of(f.2)).collect();
            let policy: Vec<Vec<f64>> = mine.iter().map(|f| samples_of(f.3)).collect();
            let split = hand_sim::scene::placements(point.task)
                .into_iter()
                .find(|p| p.name == placement)
                .map_or(Split::Test, |p| p.split);
            Some(BoundRow {
                task: point.task,
                placement,
                split,
                seeds: mine.iter().map(|f| f.0).collect(),
                controller_per_seed: controller
                    .iter()
                    .map(|v| v.iter().sum::<f64>() / v.len().max(1) as f64)
                    .collect(),
                controller: seed_sample_bootstrap(&controller),
                policy: seed_sample_bootstrap(&policy),
            })
        })
        .collect()
}

/// `local_bound.md`: per task a table with a row per placement: the noise-free controller
/// trained there (mean [95% seed-then-sample interval] and per seed) and its distilled policy.
pub fn markdown(summary: &ReproduceSummary) -> String {
    let mut s = String::from("# Upper bound per placement (`local_bound`)\n\n");
    let _ = writeln!(s, "- command: `{}`", summary.command);
    let _ = writeln!(s, "- commit: `{}`", summary.commit);
    let _ = writeln!(s, "- CPU: {}", summary.cpu);
    let _ = writeln!(s, "- wall time: {:.1} min", summary.wall_seconds / 60.0);
    let _ = writeln!(
        s,
        "- each row: the paper's method trained at that placement alone (one controller, \
         mixture-KL selection over the task's demonstrations), evaluated there with {} samples \
         per seed at the evaluation seeds every method shares; a row of its own, not a method: \
         no claim uses it and no setting was chosen by it\n",
        summary.samples
    );
    let fmt = |iv: &Option<Interval>| {
        iv.map_or("—".into(), |iv| {
            format!("{:.2} [{:.2}, {:.2}]", iv.mean, iv.low, iv.high)
        })
    };
    let mut tasks: Vec<hand_sim::Task> = summary.local_bound.iter().map(|r| r.task).collect();
    tasks.dedup();
    for task in tasks {
        let unit = match task {
            hand_sim::Task::Bottle => "success (1 held)",
            _ => "|rotation| (degrees)",
        };
        let _ = writeln!(s, "## {task}: {unit}\n");
        let _ = writeln!(
            s,
            "| placement | split | seeds | controller (noise-free) | per seed | policy trained there |\n|---|---|---|---|---|---|"
        );
        for r in summary.local_bound.iter().filter(|r| r.task == task) {
            let seeds: Vec<String> = r.seeds.iter().map(u64::to_string).collect();
            let per_seed: Vec<String> = r
                .controller_per_seed
                .iter()
                .map(|v| format!("{v:.2}"))
                .collect();
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} |",
                r.placement,
                r.split.name(),
                seeds.join(", "),
                fmt(&r.controller),
                per_seed.join(", "),
                fmt(&r.policy)
            );
        }
        s.push('\n');
    }
    if !summary.failed_jobs.is_empty() {
        let _ = writeln!(s, "## Failed jobs\n\n| job | error | log |\n|---|---|---|");
        crate::report::failed_job_rows(&mut s, &summary.failed_jobs);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_point_per_held_out_placement_training_there_alone() {
        let points = points(&[hand_sim::Task::Valve], None).unwrap();
        let held_out: Vec<String> = hand_sim::scene::placements(hand_sim::Task::Valve)
            .into_iter()
            .filter(|p| matches!(p.split, Split::Validation | Split::Test))
            .map(|p| p.name)
            .collect();
        assert_eq!(
            held_out.len(),
            10,
            "six validation and four test placements"
        );
        let bound: Vec<String> = points.iter().filter_map(|p| p.bound_at.clone()).collect();
        assert_eq!(bound, held_out);
        for p in &points {
            let table: toml::Table = toml::from_str(&p.config).unwrap();
            let at = p.bound_at.as_deref().unwrap();
            assert_eq!(
                table["conditions"].as_array().unwrap(),
                &vec![toml::Value::String(at.into())]
            );
            assert_eq!(p.name, format!("valve_local_bound_{at}"));
        }
        let quick = points_quick();
        assert!(
            quick[0].config.contains("per_condition = 2"),
            "{}",
            quick[0].config
        );
    }

    fn points_quick() -> Vec<GridPoint> {
        points(
            &[hand_sim::Task::Valve],
            Some("[samples]\nper_condition = 2\n"),
        )
        .unwrap()
    }

    #[test]
    fn the_abacus_has_nothing_to_bound() {
        let err = points(&[hand_sim::Task::Abacus], None)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("abacus") && err.contains("valve or bottle"),
            "{err}"
        );
    }
}
