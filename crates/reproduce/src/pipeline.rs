//! `gps-cli reproduce` as a call: [`run`] checks the [`ReproduceArgs`], plans (the paper's
//! reproduce, a sweep or a local bound), prepares or resumes the output folder and runs the
//! unfinished jobs where the [`Executor`] says, ending with the report step of
//! [`crate::finish`]; [`run_job`] is one worker's job.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::error::ReproduceError;
use crate::finish::{finished_outcomes, report, Finished, RunInfo};
use crate::on_slurm::{self, SlurmRun};
use crate::plan::{self, Layout, Plan, SWEEP_COPY};
use crate::pool::{self, Ended};
use crate::summary::{FailedJob, RanOn};
use crate::{job, local_bound, sweep};
use gps_eval::baselines::MethodKind;
use gps_run::atomic::write_atomic;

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
        let task =
            hand_sim::Task::from_name(name).map_err(|source| ReproduceError::Tasks { source })?;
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
            std::fs::remove_dir_all(&dir).map_err(ReproduceError::io(&dir, "cannot remove"))?;
        }
    }
    for file in OUTPUT_FILES
        .iter()
        .map(|f| layout.out.join(f))
        .chain([layout.plan()])
    {
        if file.exists() {
            std::fs::remove_file(&file).map_err(ReproduceError::io(&file, "cannot remove"))?;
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
        std::fs::create_dir_all(&dir).map_err(ReproduceError::io(&dir, "cannot create"))?;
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
        .map_err(|e| ReproduceError::Overlay {
            file: source,
            source: e,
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

/// Runs `gps-cli reproduce`: plans, prepares (or resumes) the output folder and runs the
/// unfinished jobs where `args.executor` says.
pub fn run(args: &ReproduceArgs) -> Result<Finished, ReproduceError> {
    let started = Instant::now();
    let commit = crate::BUILD_COMMIT.to_string();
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
