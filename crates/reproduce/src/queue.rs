//! Waiting for a Slurm submission: polls `squeue` for the array tasks still queued or
//! running, with a progress display, until none is left.
//!
//! Only `squeue` is asked, not `sacct`: clusters without a Slurm database (accounting
//! disabled) have no `sacct`, and how a job ended is known from the output folder anyway (its
//! outcome file, else the exit marker and log of [`crate::slurm`]). Interrupting the wait
//! leaves the array running; `gps-cli reproduce --collect` writes the report later.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;
use std::time::{Duration, Instant};

use crate::error::ReproduceError;
use crate::plan::{Layout, Plan};
use crate::slurm::{failure_message, Submission};

/// Consecutive failed `squeue` calls tolerated while waiting.
const MAX_SQUEUE_FAILURES: u32 = 5;

/// squeue's states of an array task that has not ended yet.
const ACTIVE_STATES: [&str; 12] = [
    "PENDING",
    "RUNNING",
    "CONFIGURING",
    "COMPLETING",
    "SUSPENDED",
    "REQUEUED",
    "REQUEUE_FED",
    "REQUEUE_HOLD",
    "RESIZING",
    "SIGNALING",
    "STAGE_OUT",
    "STOPPED",
];

/// The array tasks of Slurm job `job_id` that are still queued or running, with their state.
pub fn active_tasks(job_id: &str) -> Result<BTreeMap<usize, String>, ReproduceError> {
    let output = Command::new("squeue")
        .args(["--noheader", "--array", "--jobs", job_id, "--format=%K|%T"])
        .output()
        .map_err(|source| ReproduceError::SlurmCommand {
            program: "squeue",
            needs: format!("waiting for Slurm job {job_id} needs Slurm's squeue on PATH"),
            source,
        })?;
    let stderr = String::from_utf8_lossy(&output.stderr);
    if !output.status.success() {
        // A job that left the controller's memory is no longer known: nothing of it is active.
        if stderr.contains("Invalid job id") {
            return Ok(BTreeMap::new());
        }
        return Err(ReproduceError::Slurm(format!(
            "squeue --jobs {job_id} failed ({}): {}",
            output.status,
            stderr.trim()
        )));
    }
    Ok(parse_squeue(&String::from_utf8_lossy(&output.stdout)))
}

/// Parses `%K|%T` lines (array task id, state), keeping the tasks in an active state. A line
/// such as `0-12|PENDING` (an array not yet split into tasks) counts for each of its tasks.
fn parse_squeue(text: &str) -> BTreeMap<usize, String> {
    let mut active = BTreeMap::new();
    for line in text.lines() {
        let Some((ids, state)) = line.trim().split_once('|') else {
            continue;
        };
        if !ACTIVE_STATES.contains(&state) {
            continue;
        }
        for part in ids.split(['%']).next().unwrap_or("").split(',') {
            let bounds: Vec<Option<usize>> = part.split('-').map(|x| x.parse().ok()).collect();
            match bounds[..] {
                [Some(k)] => {
                    active.insert(k, state.to_string());
                }
                [Some(a), Some(b)] => {
                    for k in a..=b {
                        active.insert(k, state.to_string());
                    }
                }
                _ => {}
            }
        }
    }
    active
}

/// Waits until no task of `submission` is queued or running, polling every `poll`, and says
/// as each one ends whether its job finished (its outcome exists) or failed, and why.
/// `already_done` counts the plan's jobs finished before this submission.
pub fn wait(
    plan: &Plan,
    layout: &Layout,
    submission: &Submission,
    already_done: usize,
    poll: Duration,
    quiet: bool,
) -> Result<(), ReproduceError> {
    let bar = crate::pool::progress(quiet, plan.jobs.len(), already_done);
    let started = Instant::now();
    let mut open: BTreeSet<usize> = submission.tasks.iter().copied().collect();
    // A task gone from the queue whose outcome is not there yet gets one more poll: a shared
    // filesystem may show the files a little later than the controller shows the end.
    let mut missing_once: BTreeSet<usize> = BTreeSet::new();
    let mut squeue_failures = 0;
    loop {
        // A busy controller may time out now and then; only a persistent failure ends the wait
        // (the array goes on, and `--collect` reports it later).
        let active = match active_tasks(&submission.job_id) {
            Ok(active) => {
                squeue_failures = 0;
                active
            }
            Err(e) if squeue_failures < MAX_SQUEUE_FAILURES => {
                squeue_failures += 1;
                bar.set_message(format!("{e}; retrying"));
                std::thread::sleep(poll);
                continue;
            }
            Err(e) => return Err(e),
        };
        let ended: Vec<usize> = open
            .iter()
            .copied()
            .filter(|k| !active.contains_key(k))
            .collect();
        for k in ended {
            let job = &plan.jobs[k];
            let line = if layout.result(job).exists() {
                format!("{}: done (array task {k})", job.name())
            } else if missing_once.insert(k) {
                continue;
            } else {
                format!(
                    "{}: FAILED (array task {k}, log {}): {}",
                    job.name(),
                    crate::slurm::SlurmLayout::log_name(k),
                    failure_message(layout, k)
                )
            };
            open.remove(&k);
            crate::pool::say(&bar, quiet, &line);
            bar.inc(1);
        }
        if open.is_empty() {
            break;
        }
        let running = active.values().filter(|s| *s == "RUNNING").count();
        bar.set_message(format!(
            "Slurm job {}: {running} running, {} waiting",
            submission.job_id,
            open.len() - running.min(open.len())
        ));
        bar.tick();
        std::thread::sleep(poll);
    }
    bar.finish_and_clear();
    if !quiet {
        eprintln!(
            "reproduce: Slurm job {} ended after {:.0} s",
            submission.job_id,
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squeue_lines_give_the_active_array_tasks() {
        let text = "3|RUNNING\n5-7,9|PENDING\n4|COMPLETED\n10-12%2|PENDING\nN/A|RUNNING\n";
        let active = parse_squeue(text);
        let keys: Vec<usize> = active.keys().copied().collect();
        assert_eq!(keys, [3, 5, 6, 7, 9, 10, 11, 12]);
        assert_eq!(active[&3], "RUNNING");
        assert_eq!(active[&9], "PENDING");
    }
}
