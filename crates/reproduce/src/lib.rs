//! gps-reproduce: the paper's reproduce pipeline as a library (what `gps-cli reproduce`
//! runs): trains and evaluates every method of the paper's three experiments (valve, abacus,
//! bottle) at every training seed and writes the complete report: one eval JSON per task,
//! method and seed, every raw measurement as CSV and JSON, the valve box plot (SVG), the claim
//! checks per seed and across seeds, the tables with confidence intervals in Markdown, and the
//! time per job.
//!
//! The work is a table of independent jobs ([`plan`]), run by a pool of worker processes
//! ([`pool`], one [`job`] each) or as a Slurm array ([`on_slurm`]). A job is done when its
//! outcome file exists, so a reproduce started again with the same `--out` keeps the finished
//! jobs and resumes the others from their training checkpoints. A worker is the running
//! binary itself, started as `<binary> reproduce --job K --out OUT` (gps-cli, which calls
//! [`run_job`]), and its error is read from the last `gps-cli: error: ` line of its log.
//!
//! Every fallible function returns [`ReproduceError`]. The crate sits on gps-eval (the
//! evaluations, the methods, the claims), gps-run (training, configs, atomic writes, figures)
//! and hand-sim; gps-cli builds on it.

pub mod error;
pub mod job;
pub mod local_bound;
pub mod on_slurm;
pub mod plan;
pub mod pool;
pub mod queue;
pub mod report;
pub mod slurm;
pub mod sweep;
pub mod sweep_report;
pub mod verdicts;

use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

pub use error::ReproduceError;
use gps_eval::baselines::MethodKind;
use gps_run::atomic::write_atomic;
pub use on_slurm::{collect, resubmit_failed, SlurmRun};
use plan::{Layout, Plan};
use pool::Ended;
use report::{CellInterval, SeededReport};
use verdicts::ClaimOverSeeds;

/// Outer iterations per training run in `--quick` mode.
pub const QUICK_ITERATIONS: usize = 1;
/// What `--quick` overrides in every trained method's config: [`QUICK_ITERATIONS`] iteration
/// of two samples per condition and a short policy regression, so that every job runs the
/// whole pipeline in seconds. It checks the pipeline, not the paper's claims.
const QUICK_OVERLAY: &str = "[samples]\nper_condition = 2\n[policy]\nepochs = 10\n";
/// Samples per placement in `--quick` mode unless `--samples` is given.
pub const QUICK_SAMPLES: usize = 2;
/// The training seeds unless `--seeds` is given.
pub const DEFAULT_SEEDS: [u64; 3] = [1, 2, 3];

/// The files `reproduce` writes at the top of its output folder (besides the folders of
/// [`Layout::folders`] and `plan.json`).
const OUTPUT_FILES: [&str; 9] = [
    "measurements.csv",
    "valve_rotation.svg",
    "generalization_valve.svg",
    "generalization_bottle.svg",
    "results.json",
    "report.md",
    "sweep.md",
    "local_bound.md",
    SWEEP_COPY,
];

/// The copy of the sweep file a sweep's output folder keeps (what its jobs were planned from).
const SWEEP_COPY: &str = "sweep.toml";

/// The parsed `reproduce` arguments.
pub struct ReproduceArgs {
    pub out: PathBuf,
    /// Samples per placement (default 10, or `QUICK_SAMPLES` with `quick`).
    pub samples: Option<usize>,
    /// Tiny training runs (`QUICK_ITERATIONS`) to check the pipeline, not the claims.
    pub quick: bool,
    /// Replace an existing output folder instead of resuming it.
    pub force: bool,
    /// Base seed of the evaluation samples.
    pub seed: u64,
    /// Training seeds.
    pub seeds: Vec<u64>,
    /// Task names (`--tasks`); empty means every task.
    pub tasks: Vec<String>,
    /// A sweep file to run instead of the paper's reproduce (`--sweep`); the settings above
    /// then come from it.
    pub sweep: Option<PathBuf>,
    /// Run the upper bound per placement ([`local_bound`]) instead of the paper's reproduce.
    pub local_bound: bool,
    /// Where the jobs run.
    pub executor: Executor,
    pub quiet: bool,
}

/// Time spent on one job.
#[derive(Debug, Clone, Serialize)]
pub struct JobTiming {
    pub task: hand_sim::Task,
    pub method: gps_eval::method::Method,
    pub seed: u64,
    /// 0 for the hand-designed baselines.
    pub train_seconds: f64,
    pub eval_seconds: f64,
}

/// Where a report's jobs ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RanOn {
    LocalPool,
    SlurmArray,
}

/// How the jobs of a report ran, as the report tells it.
struct RunInfo {
    /// The command-line flags that say it (`--jobs 2`, `--slurm`, `--collect`).
    flags: String,
    workers: usize,
    ran_on: RanOn,
}

/// A job that failed in this invocation.
#[derive(Debug, Clone, Serialize)]
pub struct FailedJob {
    pub job: String,
    pub error: String,
    /// Its log, relative to the output folder.
    pub log: String,
}

/// `results.json`: everything the report was made from.
#[derive(Debug, Clone, Serialize)]
pub struct ReproduceSummary {
    pub command: String,
    pub commit: String,
    /// The CPU's model name, and which libtorch kernels ran (see `gps_policy::libtorch_cpu`):
    /// the policy network's numbers depend on them.
    pub cpu: String,
    pub libtorch_kernels: String,
    pub quick: bool,
    pub samples: usize,
    pub training_iterations: Option<usize>,
    pub seeds: Vec<u64>,
    /// Jobs run at once by a local pool; the array tasks of the last submission on Slurm.
    pub workers: usize,
    pub ran_on: RanOn,
    pub wall_seconds: f64,
    pub timings: Vec<JobTiming>,
    pub claims: Vec<ClaimOverSeeds>,
    pub intervals: Vec<CellInterval>,
    pub failed_jobs: Vec<FailedJob>,
    pub reports: Vec<SeededReport>,
    /// The generalization curves of the valve and the bottle, every method's (none in a
    /// sweep).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub generalization: Vec<gps_eval::generalization::TaskCurves>,
    /// A sweep's results per grid point (none for the paper's reproduce).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub points: Vec<sweep_report::PointResult>,
    /// A local-bound study's rows, one per placement (none otherwise).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub local_bound: Vec<local_bound::BoundRow>,
}

/// The commit of the working directory's git checkout (with `-dirty` when tracked files
/// changed), or `unknown` outside one.
fn current_commit() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    match git(&["rev-parse", "--short", "HEAD"]) {
        Some(hash) if !hash.is_empty() => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty {
                format!("{hash}-dirty")
            } else {
                hash
            }
        }
        _ => "unknown".into(),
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

pub(crate) fn to_json<T: Serialize>(value: &T) -> Result<Vec<u8>, ReproduceError> {
    serde_json::to_vec_pretty(value).map_err(|e| ReproduceError::Failed(e.to_string()))
}

/// The plan these arguments ask for, after checking them.
fn requested_plan(args: &ReproduceArgs) -> Result<Plan, ReproduceError> {
    if matches!(args.executor, Executor::Local { jobs: 0 }) {
        return Err(ReproduceError::Usage("--jobs: expected at least 1".into()));
    }
    if let Some(file) = &args.sweep {
        return sweep::load(file);
    }
    let samples = args
        .samples
        .unwrap_or(if args.quick { QUICK_SAMPLES } else { 10 });
    if samples == 0 {
        return Err(ReproduceError::Usage(
            "--samples: expected at least 1".into(),
        ));
    }
    if args.seeds.is_empty() {
        return Err(ReproduceError::Usage(
            "--seeds: expected at least one seed".into(),
        ));
    }
    if let Some(s) = args
        .seeds
        .iter()
        .enumerate()
        .find_map(|(i, s)| args.seeds[..i].contains(s).then_some(s))
    {
        return Err(ReproduceError::Usage(format!(
            "--seeds: seed {s} is given twice (expected distinct seeds)"
        )));
    }
    let iterations = args.quick.then_some(QUICK_ITERATIONS);
    if args.local_bound {
        let tasks = if args.tasks.is_empty() {
            vec![hand_sim::Task::Valve, hand_sim::Task::Bottle]
        } else {
            requested_tasks(&args.tasks)?
        };
        let points = local_bound::points(&tasks, args.quick.then_some(QUICK_OVERLAY))?;
        return Ok(Plan {
            quick_iterations: iterations,
            ..Plan::sweep(points, &args.seeds, samples, args.seed)
        });
    }
    let tasks = requested_tasks(&args.tasks)?;
    Ok(Plan::new(
        &tasks,
        &args.seeds,
        samples,
        args.seed,
        iterations,
    ))
}

/// The tasks `--tasks` names, in the paper's order; none named means every task.
fn requested_tasks(names: &[String]) -> Result<Vec<hand_sim::Task>, ReproduceError> {
    if names.is_empty() {
        return Ok(plan::TASKS.to_vec());
    }
    let mut tasks = Vec::new();
    for name in names {
        let task = hand_sim::Task::from_name(name)
            .map_err(|e| ReproduceError::Usage(format!("--tasks: {e}")))?;
        if tasks.contains(&task) {
            return Err(ReproduceError::Usage(format!(
                "--tasks: task `{name}` is given twice (expected distinct tasks)"
            )));
        }
        tasks.push(task);
    }
    Ok(plan::TASKS
        .into_iter()
        .filter(|t| tasks.contains(t))
        .collect())
}

/// Removes everything an earlier reproduce wrote into `layout.out`.
fn clear(layout: &Layout) -> Result<(), ReproduceError> {
    for dir in layout.folders() {
        if dir.exists() {
            std::fs::remove_dir_all(&dir)
                .map_err(|e| ReproduceError::file(&dir, format!("cannot remove: {e}")))?;
        }
    }
    for file in OUTPUT_FILES
        .iter()
        .map(|f| layout.out.join(f))
        .chain([layout.plan()])
    {
        if file.exists() {
            std::fs::remove_file(&file)
                .map_err(|e| ReproduceError::file(&file, format!("cannot remove: {e}")))?;
        }
    }
    Ok(())
}

/// Prepares the output folder for `plan`: a new or emptied folder gets the plan and the
/// trained baselines' configs; a folder holding the same plan is resumed as it is; anything
/// else needs `--force`. A sweep's file is copied into the folder as `sweep.toml`.
fn prepare(
    layout: &Layout,
    plan: &Plan,
    force: bool,
    sweep: Option<&Path>,
) -> Result<(), ReproduceError> {
    let non_empty = std::fs::read_dir(&layout.out).is_ok_and(|mut d| d.next().is_some());
    if non_empty && !force {
        let path = layout.plan();
        if !path.exists() {
            return Err(ReproduceError::file(
                &layout.out,
                "the output folder exists, is not empty and holds no reproduce (plan.json) to resume (use --force to replace its contents)",
            ));
        }
        if plan::load(&path)? != *plan {
            return Err(ReproduceError::file(
                &path,
                "the output folder holds a reproduce with other settings (tasks, seeds, samples, --seed or --quick); use the same settings to resume it, or --force to replace it",
            ));
        }
        return Ok(());
    }
    clear(layout)?;
    for dir in layout.folders() {
        std::fs::create_dir_all(&dir)
            .map_err(|e| ReproduceError::file(&dir, format!("cannot create: {e}")))?;
    }
    if let Some(file) = sweep {
        let text = std::fs::read(file).map_err(|e| ReproduceError::file(file, e))?;
        write_atomic(&layout.out.join(SWEEP_COPY), &text)?;
    }
    for point in &plan.points {
        write_atomic(&layout.point_config(&point.name), point.config.as_bytes())?;
    }
    let reproduce_tasks = if plan.points.is_empty() {
        &plan.tasks[..]
    } else {
        &[]
    };
    for &task in reproduce_tasks {
        for method in gps_eval::baselines::methods(task) {
            if let MethodKind::Trained { variant } = method.kind {
                if let Some(text) = job_config(
                    task,
                    method.method,
                    variant,
                    plan.quick_iterations.is_some(),
                )? {
                    write_atomic(&layout.config(task, method.method), text.as_bytes())?;
                }
            }
        }
    }
    plan::save(&layout.plan(), plan)
}

/// The config overlay a trained method's jobs train with, if any: its variant of the task's
/// preset, with [`QUICK_OVERLAY`] on top in quick mode.
pub fn job_config(
    task: hand_sim::Task,
    method: gps_eval::method::Method,
    variant: Option<&str>,
    quick: bool,
) -> Result<Option<String>, ReproduceError> {
    if !quick {
        return Ok(variant.map(str::to_string));
    }
    let source = format!("the {} {method} variant", task.name());
    let mut table = gps_run::config::parse_table(variant.unwrap_or(""), &source)?;
    gps_run::config::merge(
        &mut table,
        gps_run::config::parse_table(QUICK_OVERLAY, "the quick overlay")?,
    );
    toml::to_string(&table)
        .map(Some)
        .map_err(|e| ReproduceError::Config {
            file: source,
            message: e.to_string(),
        })
}

/// Runs `gps-cli reproduce --job K --out OUT`: job K of the plan saved in OUT.
pub fn run_job(out: &Path, index: usize) -> Result<(), ReproduceError> {
    let layout = Layout { out: out.into() };
    let plan = plan::load(&layout.plan())?;
    job::run(&plan, &layout, index).map(|_| ())
}

/// Where a reproduce's jobs run.
pub enum Executor {
    /// A pool of this many worker processes on this machine (`--jobs`).
    Local { jobs: usize },
    /// Array tasks of a Slurm job (`--slurm`).
    Slurm(SlurmRun),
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

/// The outcomes of the plan's finished jobs, by index.
fn finished_outcomes(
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

/// Runs `gps-cli reproduce`: plans, prepares (or resumes) the output folder and runs the
/// unfinished jobs where `args.executor` says.
pub fn run(args: &ReproduceArgs) -> Result<Finished, ReproduceError> {
    let started = Instant::now();
    // The tree as the run found it: edits made while it runs do not change what it ran.
    let commit = current_commit();
    let plan = requested_plan(args)?;
    let layout = Layout {
        out: args.out.clone(),
    };
    prepare(&layout, &plan, args.force, args.sweep.as_deref())?;
    let done = finished_outcomes(&layout, &plan)?.len();
    if !args.quiet && done > 0 {
        eprintln!(
            "reproduce: resuming {}: {done} of {} jobs already done",
            layout.out.display(),
            plan.jobs.len()
        );
    }
    match &args.executor {
        Executor::Local { jobs } => {
            let errors = run_locally(&layout, &plan, *jobs, args.quiet)?;
            let how = RunInfo {
                flags: format!("--jobs {jobs}"),
                workers: *jobs,
                ran_on: RanOn::LocalPool,
            };
            let failure = |_: &Layout, plan: &Plan, k: usize| local_failure(plan, k, &errors);
            report(&layout, &plan, commit, started, &how, &failure)
                .map(|s| Finished::Report(Box::new(s)))
        }
        Executor::Slurm(run) => {
            on_slurm::run_on_slurm(&layout, &plan, run, commit, started, args.quiet)
        }
    }
}

/// Runs the plan's unfinished jobs in a local pool of `jobs` workers and returns the error
/// of each worker that failed, by job index.
fn run_locally(
    layout: &Layout,
    plan: &Plan,
    jobs: usize,
    quiet: bool,
) -> Result<BTreeMap<usize, String>, ReproduceError> {
    let outcomes = finished_outcomes(layout, plan)?;
    let pending: Vec<usize> = (0..plan.jobs.len())
        .filter(|k| !outcomes.contains_key(k))
        .collect();
    let ended = pool::run(plan, layout, &pending, outcomes.len(), jobs, quiet)?;
    Ok(ended
        .into_iter()
        .filter_map(|(k, how)| match how {
            Ended::Failed(error) => Some((k, error)),
            Ended::Finished => None,
        })
        .collect())
}

/// A job without an outcome after a local pool run, with its worker's error.
fn local_failure(plan: &Plan, k: usize, errors: &BTreeMap<usize, String>) -> FailedJob {
    let job = &plan.jobs[k];
    FailedJob {
        job: job.name(),
        error: errors
            .get(&k)
            .cloned()
            .unwrap_or_else(|| "the worker exited without writing its outcome".into()),
        log: format!("logs/{}.log", job.name()),
    }
}

/// The report step every way of running ends with: reads every finished job's outcome from
/// the folder, lists the others as failed (described by `failure`), and writes the outputs.
fn report(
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
    let seeds: Vec<String> = plan.seeds.iter().map(u64::to_string).collect();
    let mut command = format!(
        "gps-cli reproduce --out {} --samples {} --seeds {} {}",
        out.display(),
        plan.samples,
        seeds.join(","),
        how.flags
    );
    if local_bound::is_local_bound(plan) {
        let tasks: Vec<&str> = plan.tasks.iter().map(|t| t.name()).collect();
        command = format!(
            "gps-cli reproduce --local-bound --tasks {} --out {} --samples {} --seeds {} {}",
            tasks.join(","),
            out.display(),
            plan.samples,
            seeds.join(","),
            how.flags
        );
    } else if !plan.points.is_empty() {
        command = format!(
            "gps-cli reproduce --sweep {} --out {} {}",
            out.join(SWEEP_COPY).display(),
            out.display(),
            how.flags
        );
    } else if plan.tasks != plan::TASKS {
        let tasks: Vec<&str> = plan.tasks.iter().map(|t| t.name()).collect();
        command.push_str(&format!(" --tasks {}", tasks.join(",")));
    }
    let quick = plan.quick_iterations.is_some();
    if quick {
        command.push_str(" --quick");
    }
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
    if local_bound::is_local_bound(plan) {
        write_atomic(&out.join("results.json"), &to_json(summary)?)?;
        return Ok(write_atomic(
            &out.join("local_bound.md"),
            local_bound::markdown(summary).as_bytes(),
        )?);
    }
    if !plan.points.is_empty() {
        write_atomic(&out.join("results.json"), &to_json(summary)?)?;
        return Ok(write_atomic(
            &out.join("sweep.md"),
            sweep_report::markdown(summary).as_bytes(),
        )?);
    }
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
    write_atomic(&out.join("results.json"), &to_json(summary)?)?;
    Ok(write_atomic(
        &out.join("report.md"),
        report::markdown(summary).as_bytes(),
    )?)
}
