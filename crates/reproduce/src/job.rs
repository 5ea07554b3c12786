//! One job of a reproduce, run by a worker process (`gps-cli reproduce --job K --out OUT`):
//! train the method at the job's seed (resuming its run folder where an earlier worker was
//! stopped), evaluate it, and save the outcome. A job is done exactly when its result file
//! exists, and that file is written last, atomically.

use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::Instant;

use crate::error::ReproduceError;
use crate::plan::{evaluation_placements, to_json, Job, Layout, Plan};
use gps_eval::baselines::{evaluate_hand_designed, MethodKind};
use gps_eval::eval::{evaluate_run, EvalArgs, EvalSettings};
use gps_eval::report::EvalReport;
use gps_run::atomic::write_atomic;

/// What a finished job leaves in `OUT/jobs/<name>.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct JobOutcome {
    pub job: Job,
    pub report: EvalReport,
    /// The paper's reproduce, valve and bottle: the evaluation at the generalization curve's
    /// offsets ([`gps_eval::generalization::reproduce_offsets`]); none in a sweep (the curve
    /// crosses the test placements' offsets) and for the abacus (no placement axis).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curve: Option<EvalReport>,
    /// A local-bound job ([`crate::local_bound`]): the distilled policy at the job's
    /// placement; `report` then holds its noise-free controller's evaluation there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bound_policy: Option<EvalReport>,
    /// Training time of this worker (0 for the hand-designed baselines; only the resumed part
    /// when an earlier worker had trained some iterations).
    pub train_seconds: f64,
    pub eval_seconds: f64,
}

/// Trains (if the method is trained) and evaluates job `index` of `plan`, then writes its eval
/// report and its outcome.
pub fn run(plan: &Plan, layout: &Layout, index: usize) -> Result<JobOutcome, ReproduceError> {
    let job = plan.jobs.get(index).ok_or_else(|| {
        ReproduceError::Usage(format!(
            "--job {index}: the plan in {} has {} jobs (0 to {})",
            layout.plan().display(),
            plan.jobs.len(),
            plan.jobs.len().saturating_sub(1)
        ))
    })?;
    let method = job.method()?;
    let (settings, curve_settings) = eval_settings(plan, job);
    let bound_at = plan
        .points
        .iter()
        .find(|p| Some(&p.name) == job.point.as_ref())
        .and_then(|p| p.bound_at.clone());
    let started = Instant::now();
    let mut bound_policy = None;
    let (report, curve, train_seconds) = match method.kind {
        MethodKind::Trained { variant } => {
            let run_dir = train(plan, layout, job, variant)?;
            let train_seconds = started.elapsed().as_secs_f64();
            if let Some(placement) = &bound_at {
                let bound = crate::local_bound::evaluate(job.task, &run_dir, placement, &settings)?;
                bound_policy = Some(bound.policy);
                (bound.controller, None, train_seconds)
            } else {
                let eval = |settings: &EvalSettings| {
                    evaluate_run(&EvalArgs {
                        task: job.task,
                        run: run_dir.clone(),
                        out: None,
                        settings: settings.clone(),
                    })
                };
                let report = eval(&settings)?;
                let curve = curve_settings.as_ref().map(eval).transpose()?;
                (report, curve, train_seconds)
            }
        }
        MethodKind::HandDesigned { sequence } => {
            let eval =
                |s: &EvalSettings| evaluate_hand_designed(job.task, method.method, sequence, s);
            let report = eval(&settings)?;
            let curve = curve_settings.as_ref().map(eval).transpose()?;
            (report, curve, 0.0)
        }
    };
    if report.method != method.method {
        return Err(ReproduceError::Usage(format!(
            "{}: the trained run reports method `{}` (its config does not select the `{}` variant)",
            job.name(),
            report.method,
            method.method
        )));
    }
    let outcome = JobOutcome {
        job: job.clone(),
        report,
        curve,
        bound_policy,
        train_seconds,
        eval_seconds: started.elapsed().as_secs_f64() - train_seconds,
    };
    write_atomic(
        &layout.eval(job),
        &to_json(&outcome.report, "a job's eval report")?,
    )?;
    write_atomic(&layout.result(job), &to_json(&outcome, "a job's outcome")?)?;
    Ok(outcome)
}

/// The settings `job` is evaluated with: at the plan's placements ([`evaluation_placements`]),
/// and in the paper's reproduce, for the valve and the bottle, also at the generalization
/// curve's offsets.
fn eval_settings(plan: &Plan, job: &Job) -> (EvalSettings, Option<EvalSettings>) {
    let settings = EvalSettings {
        samples: plan.samples,
        placements: evaluation_placements(plan),
        offsets: None,
        vent: Default::default(),
        seed: plan.eval_seed,
        trace: false,
    };
    let curve_settings = gps_eval::generalization::reproduce_offsets(job.task)
        .filter(|_| plan.points.is_empty())
        .map(|offsets| EvalSettings {
            offsets: Some(offsets),
            ..settings.clone()
        });
    (settings, curve_settings)
}

/// Trains `job`'s method (its `variant` of the preset) in the job's run folder and returns
/// the folder.
fn train(
    plan: &Plan,
    layout: &Layout,
    job: &Job,
    variant: Option<&str>,
) -> Result<PathBuf, ReproduceError> {
    let run_dir = layout.run(job);
    // A run folder with a saved config was started by an earlier worker: continue it.
    let resume = run_dir.join("config.toml").exists();
    gps_run::train::run(&gps_run::TrainRequest {
        task: job.task,
        config_file: layout.job_config(job, variant, plan.quick_iterations.is_some()),
        seed: Some(job.seed),
        iterations: plan.quick_iterations,
        out: run_dir.clone(),
        resume,
        force: !resume,
        quiet: true,
        stop_after: None,
        keep_checkpoints: false,
    })?;
    Ok(run_dir)
}

/// Reads a finished job's outcome, or `None` when the job has not finished.
pub fn load_outcome(layout: &Layout, job: &Job) -> Result<Option<JobOutcome>, ReproduceError> {
    let path = layout.result(job);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| ReproduceError::file(&path, e))?;
    let outcome: JobOutcome =
        serde_json::from_str(&text).map_err(ReproduceError::corrupt(&path, "a job outcome"))?;
    if outcome.job != *job {
        return Err(ReproduceError::file(
            &path,
            format!(
                "holds the outcome of job {}, not {}",
                outcome.job.name(),
                job.name()
            ),
        ));
    }
    Ok(Some(outcome))
}
