//! The pool that runs a reproduce's unfinished jobs, each in its own worker process
//! (`gps-cli reproduce --job K --out OUT`), at most `jobs` at a time.
//!
//! A process per job, rather than a thread, keeps every job exactly as it is when run alone:
//! libtorch's thread settings and random state, rayon's pool and the peak-memory figure in the
//! run's summary belong to that job only, so the output does not depend on `--jobs`. A worker
//! that fails leaves the others running; its error is read from its log. Workers die with the
//! pool (Linux's parent-death signal), so a killed reproduce leaves no orphan writing into the
//! folder that a restarted one resumes.

use indicatif::{ProgressBar, ProgressStyle};
use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::error::ReproduceError;
use crate::plan::{Job, Layout, Plan};

/// How a job ended in this pool.
#[derive(Debug, Clone)]
pub enum Ended {
    Finished,
    /// The worker failed; the message is its error line (or its exit status).
    Failed(String),
}

struct Running {
    index: usize,
    child: Child,
    started: Instant,
}

/// Starts the worker of job `index`, its stdout and stderr going to the job's log.
fn spawn(
    exe: &PathBuf,
    layout: &Layout,
    plan: &Plan,
    index: usize,
) -> Result<Child, ReproduceError> {
    let log_path = layout.log(&plan.jobs[index]);
    let log = File::create(&log_path).map_err(|e| ReproduceError::file(&log_path, e))?;
    let err = log
        .try_clone()
        .map_err(|e| ReproduceError::file(&log_path, e))?;
    let mut command = Command::new(exe);
    command
        .args(["reproduce", "--job", &index.to_string(), "--out"])
        .arg(&layout.out)
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err);
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: prctl is async-signal-safe and touches no memory of the parent.
        unsafe {
            command.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
    command
        .spawn()
        .map_err(ReproduceError::io(exe, "cannot start a reproduce worker"))
}

/// The binary the workers run: this very one. On Linux `/proc/self/exe` names the running
/// file even after a rebuild has replaced it at its path, so a pool started before a `cargo
/// build` does not hand its remaining jobs to the new binary.
fn worker_binary() -> Result<PathBuf, ReproduceError> {
    let this = PathBuf::from("/proc/self/exe");
    if cfg!(target_os = "linux") && this.exists() {
        return Ok(this);
    }
    std::env::current_exe().map_err(|source| ReproduceError::Worker {
        what: "cannot find the gps-cli binary",
        source,
    })
}

/// The worker's error message: the last `gps-cli: error:` line of its log, or its status.
fn failure_message(layout: &Layout, job: &Job, status: std::process::ExitStatus) -> String {
    std::fs::read_to_string(layout.log(job))
        .ok()
        .and_then(|log| {
            log.lines()
                .rev()
                .find_map(|l| l.strip_prefix("gps-cli: error: ").map(str::to_string))
        })
        .unwrap_or_else(|| format!("the worker exited with {status}"))
}

/// Estimated seconds left: each unfinished job is expected to take as long as the finished
/// jobs of its task and method did on average (else of its task, else of any), spread over
/// the pool's workers; the running jobs' elapsed time is taken off.
fn eta_seconds(
    plan: &Plan,
    durations: &BTreeMap<usize, f64>,
    unfinished: &[usize],
    running: &[Running],
    workers: usize,
) -> Option<f64> {
    let mean_of = |same: &dyn Fn(&Job) -> bool| {
        let xs: Vec<f64> = durations
            .iter()
            .filter(|(k, _)| same(&plan.jobs[**k]))
            .map(|(_, d)| *d)
            .collect();
        (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
    };
    let mut total = 0.0;
    for &k in unfinished {
        let job = &plan.jobs[k];
        let estimate = mean_of(&|j| j.task == job.task && j.method == job.method)
            .or_else(|| mean_of(&|j| j.task == job.task))
            .or_else(|| mean_of(&|_| true))?;
        let elapsed = running
            .iter()
            .find(|r| r.index == k)
            .map_or(0.0, |r| r.started.elapsed().as_secs_f64());
        total += (estimate - elapsed).max(0.0);
    }
    Some(total / workers as f64)
}

/// A line about a job that ended, above the progress bar; on stderr when the bar draws
/// nothing (not a terminal: a log file, CI); nothing with `quiet`.
pub(crate) fn say(bar: &ProgressBar, quiet: bool, line: &str) {
    if quiet {
        return;
    }
    if bar.is_hidden() {
        eprintln!("{line}");
    } else {
        bar.println(line);
    }
}

/// The jobs' progress bar (hidden with `quiet`), `done` of `total` finished already: the
/// local pool's and the Slurm queue's.
pub(crate) fn progress(quiet: bool, total: usize, done: usize) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} jobs {pos}/{len} [{bar:30}] {elapsed} {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_position(done as u64);
    bar
}

/// Runs the jobs `pending` (indices into `plan.jobs`) with at most `workers` at once and
/// returns how each ended. `already_done` only counts toward the progress display.
pub fn run(
    plan: &Plan,
    layout: &Layout,
    pending: &[usize],
    already_done: usize,
    workers: usize,
    quiet: bool,
) -> Result<BTreeMap<usize, Ended>, ReproduceError> {
    let exe = worker_binary()?;
    let bar = progress(quiet, plan.jobs.len(), already_done);
    let mut queue: VecDeque<usize> = pending.iter().copied().collect();
    let mut running: Vec<Running> = Vec::new();
    let mut ended = BTreeMap::new();
    let mut durations = BTreeMap::new();
    while !queue.is_empty() || !running.is_empty() {
        while running.len() < workers.max(1) {
            let Some(index) = queue.pop_front() else {
                break;
            };
            let child = spawn(&exe, layout, plan, index)?;
            running.push(Running {
                index,
                child,
                started: Instant::now(),
            });
        }
        std::thread::sleep(Duration::from_millis(100));
        let mut still = Vec::with_capacity(running.len());
        for mut r in running {
            let status = r
                .child
                .try_wait()
                .map_err(|source| ReproduceError::Worker {
                    what: "waiting for a reproduce worker",
                    source,
                })?;
            let Some(status) = status else {
                still.push(r);
                continue;
            };
            let job = &plan.jobs[r.index];
            let seconds = r.started.elapsed().as_secs_f64();
            let outcome = if status.success() {
                durations.insert(r.index, seconds);
                Ended::Finished
            } else {
                Ended::Failed(failure_message(layout, job, status))
            };
            let line = match &outcome {
                Ended::Finished => format!("{}: done in {seconds:.1} s", job.name()),
                Ended::Failed(e) => format!("{}: FAILED after {seconds:.1} s: {e}", job.name()),
            };
            say(&bar, quiet, &line);
            bar.inc(1);
            ended.insert(r.index, outcome);
        }
        running = still;
        let unfinished: Vec<usize> = queue
            .iter()
            .copied()
            .chain(running.iter().map(|r| r.index))
            .collect();
        let eta = eta_seconds(plan, &durations, &unfinished, &running, workers.max(1))
            .map_or("estimating time left".to_string(), |s| {
                format!("about {:.0} min left", (s / 60.0).ceil())
            });
        let names: Vec<String> = running.iter().map(|r| plan.jobs[r.index].name()).collect();
        bar.set_message(format!(
            "{} running ({}), {} queued; {eta}",
            running.len(),
            names.join(", "),
            queue.len()
        ));
        bar.tick();
    }
    bar.finish_and_clear();
    Ok(ended)
}
