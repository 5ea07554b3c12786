//! The report step every way of running a plan ends with (a local pool, a Slurm array,
//! `--collect`): read every finished job's outcome from the output folder, list the others as
//! failed, summarise them into a [`ReproduceSummary`], and write the outputs (`results.json`,
//! `measurements.csv`, the figures and `report.md`, `sweep.md` or `local_bound.md`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::error::ReproduceError;
use crate::job;
use crate::local_bound;
use crate::plan::{self, to_json, Layout, Plan, SWEEP_COPY};
use crate::report;
use crate::slurm;
use crate::summary::{FailedJob, JobTiming, RanOn, ReproduceSummary, SeededReport};
use crate::sweep_report;
use crate::verdicts;
use gps_run::atomic::write_atomic;

/// How the jobs of a report ran, as the report tells it.
pub(crate) struct RunInfo {
    /// The command-line flags that say it (`--jobs 2`, `--slurm`, `--collect`).
    pub(crate) flags: String,
    pub(crate) workers: usize,
    pub(crate) ran_on: RanOn,
}

/// How an invocation of reproduce ended.
pub enum Finished {
    /// Every job ran (or failed) and the report is written.
    Report(Box<ReproduceSummary>),
    /// Jobs were submitted to Slurm and not waited for (`--no-wait`).
    Submitted {
        submission: slurm::Submission,
        script: PathBuf,
    },
    /// The script was written, not submitted (`--dry-run`); `tasks` jobs were to run.
    DryRun { script: PathBuf, tasks: usize },
}

impl Finished {
    /// The line a reproduce into `out` ends with ([`ReproduceSummary::closing_line`] once the
    /// report is written, which is an error when jobs failed), or what was submitted or
    /// written for Slurm.
    pub fn closing_line(&self, out: &Path) -> Result<String, ReproduceError> {
        match self {
            Finished::Report(summary) => summary.closing_line(out),
            Finished::Submitted { submission, script } => Ok(format!(
                "submitted {} jobs as Slurm job {} ({}); `gps-cli reproduce --collect --out {}` writes the report once they have ended\n",
                submission.tasks.len(),
                submission.job_id,
                script.display(),
                out.display()
            )),
            Finished::DryRun { script, tasks } => Ok(format!(
                "wrote {} ({tasks} jobs to submit; nothing submitted)\n",
                script.display()
            )),
        }
    }
}

/// The first `model name` of /proc/cpuinfo, or `unknown` where there is none.
fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find_map(|l| l.strip_prefix("model name")?.split_once(':'))
                .map(|(_, name)| name.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// The outcomes of the plan's finished jobs, by index.
pub(crate) fn finished_outcomes(
    layout: &Layout,
    plan: &Plan,
) -> Result<BTreeMap<usize, job::JobOutcome>, ReproduceError> {
    let mut outcomes = BTreeMap::new();
    for (k, job) in plan.jobs.iter().enumerate() {
        if let Some(outcome) = job::load_outcome(layout, job)? {
            outcomes.insert(k, outcome);
        }
    }
    Ok(outcomes)
}

/// The report step every way of running ends with: reads every finished job's outcome from
/// the folder, lists the others as failed (described by `failure`), and writes the outputs.
pub(crate) fn report(
    layout: &Layout,
    plan: &Plan,
    commit: String,
    started: Instant,
    how: &RunInfo,
    failure: &dyn Fn(&Layout, &Plan, usize) -> FailedJob,
) -> Result<ReproduceSummary, ReproduceError> {
    let outcomes = finished_outcomes(layout, plan)?;
    let failed_jobs: Vec<FailedJob> = (0..plan.jobs.len())
        .filter(|k| !outcomes.contains_key(k))
        .map(|k| failure(layout, plan, k))
        .collect();
    let summary = summarise(
        &layout.out,
        plan,
        commit,
        &outcomes,
        failed_jobs,
        started,
        how,
    );
    write_outputs(layout, plan, &summary)?;
    Ok(summary)
}

/// The summary of a reproduce from its jobs' outcomes, in report order.
fn summarise(
    out: &Path,
    plan: &Plan,
    commit: String,
    outcomes: &BTreeMap<usize, job::JobOutcome>,
    failed_jobs: Vec<FailedJob>,
    started: Instant,
    how: &RunInfo,
) -> ReproduceSummary {
    let finished: Vec<&job::JobOutcome> = plan
        .report_order()
        .into_iter()
        .filter_map(|j| outcomes.values().find(|o| o.job == *j))
        .collect();
    let reports: Vec<SeededReport> = finished
        .iter()
        .map(|o| SeededReport {
            seed: o.job.seed,
            point: o.job.point.clone(),
            report: o.report.clone(),
        })
        .collect();
    let mut by_seed: BTreeMap<u64, Vec<gps_eval::report::EvalReport>> = BTreeMap::new();
    for r in &reports {
        by_seed.entry(r.seed).or_default().push(r.report.clone());
    }
    let command = command_line(out, plan, &how.flags);
    let quick = plan.quick_iterations.is_some();
    ReproduceSummary {
        command,
        commit,
        cpu: cpu_model(),
        libtorch_kernels: gps_policy::libtorch_cpu::selection(),
        quick,
        samples: plan.samples,
        training_iterations: plan.quick_iterations,
        seeds: plan.seeds.clone(),
        workers: how.workers,
        ran_on: how.ran_on,
        wall_seconds: started.elapsed().as_secs_f64(),
        timings: finished
            .iter()
            .map(|o| JobTiming {
                task: o.job.task,
                method: o.job.method,
                seed: o.job.seed,
                train_seconds: o.train_seconds,
                eval_seconds: o.eval_seconds,
            })
            .collect(),
        claims: if plan.points.is_empty() {
            verdicts::claims_over_seeds(&plan.seeds, &by_seed)
        } else {
            Vec::new()
        },
        points: sweep_report::point_results(plan, &reports),
        local_bound: local_bound::rows(
            plan,
            &finished
                .iter()
                .filter_map(|o| {
                    let point = o.job.point.as_deref()?;
                    Some((o.job.seed, point, &o.report, o.bound_policy.as_ref()?))
                })
                .collect::<Vec<_>>(),
        ),
        intervals: report::cell_intervals(&reports),
        generalization: curves(&finished),
        failed_jobs,
        reports,
    }
}

/// The command that runs `plan` into `out` again (`flags` say how its jobs ran), as the
/// report gives it.
fn command_line(out: &Path, plan: &Plan, flags: &str) -> String {
    let seeds: Vec<String> = plan.seeds.iter().map(u64::to_string).collect();
    let mut command = format!(
        "gps-cli reproduce --out {} --samples {} --seeds {} {}",
        out.display(),
        plan.samples,
        seeds.join(","),
        flags
    );
    if local_bound::is_local_bound(plan) {
        let tasks: Vec<&str> = plan.tasks.iter().map(|t| t.name()).collect();
        command = format!(
            "gps-cli reproduce --local-bound --tasks {} --out {} --samples {} --seeds {} {}",
            tasks.join(","),
            out.display(),
            plan.samples,
            seeds.join(","),
            flags
        );
    } else if !plan.points.is_empty() {
        command = format!(
            "gps-cli reproduce --sweep {} --out {} {}",
            out.join(SWEEP_COPY).display(),
            out.display(),
            flags
        );
    } else if plan.tasks != plan::TASKS {
        let tasks: Vec<&str> = plan.tasks.iter().map(|t| t.name()).collect();
        command.push_str(&format!(" --tasks {}", tasks.join(",")));
    }
    if plan.quick_iterations.is_some() {
        command.push_str(" --quick");
    }
    command
}

/// The generalization curves of every task and method whose jobs evaluated one, in report
/// order: per method the intervals over its seeds' curve evaluations.
fn curves(finished: &[&job::JobOutcome]) -> Vec<gps_eval::generalization::TaskCurves> {
    let mut out: Vec<gps_eval::generalization::TaskCurves> = Vec::new();
    for task in hand_sim::Task::ALL {
        let Some(measure) = gps_eval::generalization::curve_measure(task) else {
            continue;
        };
        let mut methods: Vec<gps_eval::method::Method> = Vec::new();
        for o in finished
            .iter()
            .filter(|o| o.job.task == task && o.curve.is_some())
        {
            if !methods.contains(&o.job.method) {
                methods.push(o.job.method);
            }
        }
        let series: Vec<_> = methods
            .iter()
            .map(|&m| {
                let reports: Vec<&gps_eval::report::EvalReport> = finished
                    .iter()
                    .filter(|o| o.job.task == task && o.job.method == m)
                    .filter_map(|o| o.curve.as_ref())
                    .collect();
                gps_eval::generalization::series(&m.name(), &reports, measure)
            })
            .collect();
        if !series.is_empty() {
            out.push(gps_eval::generalization::TaskCurves { task, series });
        }
    }
    out
}

/// A finished reproduce's outputs: `measurements.csv`, `results.json` and the report of
/// its kind (`local_bound.md`, `sweep.md`, or the paper's `report.md` with its figures).
fn write_outputs(
    layout: &Layout,
    plan: &Plan,
    summary: &ReproduceSummary,
) -> Result<(), ReproduceError> {
    let out = &layout.out;
    write_atomic(
        &out.join("measurements.csv"),
        report::measurements_csv(&summary.reports).as_bytes(),
    )?;
    let (report_name, markdown) = if local_bound::is_local_bound(plan) {
        ("local_bound.md", local_bound::markdown(summary))
    } else if !plan.points.is_empty() {
        ("sweep.md", sweep_report::markdown(summary))
    } else {
        write_figures(out, summary)?;
        ("report.md", report::markdown(summary))
    };
    write_atomic(
        &out.join("results.json"),
        &to_json(summary, "the reproduce summary")?,
    )?;
    Ok(write_atomic(&out.join(report_name), markdown.as_bytes())?)
}

/// The paper reproduce's figures: the valve's rotation per method and placement (when the
/// valve ran) and each task's generalization curves.
fn write_figures(out: &Path, summary: &ReproduceSummary) -> Result<(), ReproduceError> {
    if summary
        .reports
        .iter()
        .any(|r| r.report.task == hand_sim::Task::Valve)
    {
        report::write_valve_plot(&out.join("valve_rotation.svg"), &summary.reports)?;
    }
    for curves in &summary.generalization {
        let file = gps_eval::generalization::TaskCurves::file_name(curves.task);
        let title = format!(
            "{}: every method along the placement axis, all seeds",
            curves.task
        );
        gps_eval::generalization::write_curve(
            &out.join(file),
            curves.task,
            &title,
            &curves.series,
        )?;
    }
    Ok(())
}
