//! Running a reproduce's plan on Slurm: submit its unfinished jobs as an array
//! ([`crate::slurm`]), wait for them ([`crate::queue`]), and end with the same report step as
//! a local run; and the two commands that act on a folder already submitted,
//! `--resubmit-failed` and `--collect`.

use std::path::Path;
use std::time::{Duration, Instant};

use crate::error::ReproduceError;
use crate::finish::{finished_outcomes, report, Finished, RunInfo};
use crate::plan::{self, Layout, Plan};
use crate::summary::{FailedJob, RanOn, ReproduceSummary};
use crate::{queue, slurm};

/// The settings of `--slurm` (and `--resubmit-failed`).
pub struct SlurmRun {
    /// What each array task asks for; `None` keeps the script already in `OUT/slurm/`
    /// (`--resubmit-failed` without resource options).
    pub resources: Option<slurm::Resources>,
    /// How often to poll the queue while waiting; `None` returns after submitting
    /// (`--no-wait`).
    pub wait: Option<Duration>,
    /// Write the script and the job table without submitting them (`--dry-run`).
    pub dry_run: bool,
}

/// A job without an outcome after a Slurm run: its array task's error and Slurm log.
fn slurm_failure(layout: &Layout, plan: &Plan, k: usize) -> FailedJob {
    FailedJob {
        job: plan.jobs[k].name(),
        error: slurm::failure_message(layout, k),
        log: slurm::SlurmLayout::log_name(k),
    }
}

/// Submits the plan's unfinished jobs as a Slurm array (after writing the script), waits for
/// them unless told not to, and writes the report.
pub(crate) fn run_on_slurm(
    layout: &Layout,
    plan: &Plan,
    run: &SlurmRun,
    commit: String,
    started: Instant,
    quiet: bool,
) -> Result<Finished, ReproduceError> {
    let script = match &run.resources {
        Some(resources) => slurm::write_files(plan, layout, &slurm::binary()?, resources)?,
        None => slurm::SlurmLayout::new(layout).script(),
    };
    let outcomes = finished_outcomes(layout, plan)?;
    let pending: Vec<usize> = (0..plan.jobs.len())
        .filter(|k| !outcomes.contains_key(k))
        .collect();
    if run.dry_run {
        return Ok(Finished::DryRun {
            script,
            tasks: pending.len(),
        });
    }
    if !pending.is_empty() {
        ensure_nothing_queued(layout)?;
        let submission = slurm::submit(layout, &pending)?;
        if !quiet {
            eprintln!(
                "reproduce: submitted {} array tasks as Slurm job {} ({})",
                pending.len(),
                submission.job_id,
                script.display()
            );
        }
        let Some(poll) = run.wait else {
            return Ok(Finished::Submitted { submission, script });
        };
        queue::wait(plan, layout, &submission, outcomes.len(), poll, quiet)?;
    }
    let tasks = slurm::submissions(layout)?
        .last()
        .map_or(0, |s| s.tasks.len());
    report(
        layout,
        plan,
        commit,
        started,
        &RunInfo {
            flags: "--slurm".into(),
            workers: tasks,
            ran_on: RanOn::SlurmArray,
        },
        &slurm_failure,
    )
    .map(|s| Finished::Report(Box::new(s)))
}

/// Refuses to act on a folder whose last Slurm submission still has tasks in the queue:
/// submitting its jobs again would run them twice into the same folders.
fn ensure_nothing_queued(layout: &Layout) -> Result<(), ReproduceError> {
    if let Some(last) = slurm::submissions(layout)?.last() {
        let active = queue::active_tasks(&last.job_id)?;
        if !active.is_empty() {
            return Err(ReproduceError::file(
                &layout.out,
                format!(
                    "Slurm job {} still has {} array tasks queued or running; wait for them (or scancel {}) first",
                    last.job_id,
                    active.len(),
                    last.job_id
                ),
            ));
        }
    }
    Ok(())
}

/// Runs `gps-cli reproduce --resubmit-failed --out OUT`: submits again, as a new array job,
/// the jobs of the plan in OUT that have no outcome, then waits and reports as `--slurm` does.
pub fn resubmit_failed(
    out: &Path,
    run: &SlurmRun,
    quiet: bool,
) -> Result<Finished, ReproduceError> {
    let started = Instant::now();
    let commit = crate::BUILD_COMMIT.to_string();
    let layout = Layout { out: out.into() };
    let plan = plan::load(&layout.plan())?;
    let script = slurm::SlurmLayout::new(&layout).script();
    if run.resources.is_none() && !script.exists() {
        return Err(ReproduceError::file(
            &script,
            "no Slurm script to resubmit (run `gps-cli reproduce --slurm` first)",
        ));
    }
    run_on_slurm(&layout, &plan, run, commit, started, quiet)
}

/// Runs `gps-cli reproduce --collect --out OUT`: writes the report of the plan in OUT from
/// the jobs finished so far (after a `--slurm --no-wait`), listing the others as failed.
pub fn collect(out: &Path) -> Result<ReproduceSummary, ReproduceError> {
    let commit = crate::BUILD_COMMIT.to_string();
    let layout = Layout { out: out.into() };
    let plan = plan::load(&layout.plan())?;
    let submissions = slurm::submissions(&layout)?;
    // The wall time runs from the first submission; without one (a local reproduce, which
    // writes its own report) there is nothing to measure it from.
    let Some(first) = submissions.first().map(|s| s.submitted_at) else {
        return Err(ReproduceError::file(
            slurm::SlurmLayout::new(&layout).submissions(),
            "--collect reports a reproduce submitted with --slurm, and this folder records no \
             Slurm submission; a local reproduce writes its own report (run it again with the \
             same settings to write it again)",
        ));
    };
    let tasks = submissions.last().map_or(0, |s| s.tasks.len());
    let last = finished_outcomes(&layout, &plan)?
        .values()
        .filter_map(|o| {
            std::fs::metadata(layout.result(&o.job))
                .ok()?
                .modified()
                .ok()
        })
        .max()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(first, |d| d.as_secs());
    let wall = Duration::from_secs(last.saturating_sub(first));
    let started = Instant::now()
        .checked_sub(wall)
        .unwrap_or_else(Instant::now);
    report(
        &layout,
        &plan,
        commit,
        started,
        &RunInfo {
            flags: "--collect".into(),
            workers: tasks,
            ran_on: RanOn::SlurmArray,
        },
        &slurm_failure,
    )
}
