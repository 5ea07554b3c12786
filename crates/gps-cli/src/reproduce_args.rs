//! The `gps-cli reproduce` command line: its arguments, and which way of running they select
//! in gps-reproduce (a local pool, a Slurm array, one job, collecting a report), whose closing
//! line it prints.

use clap::Args;
use std::path::PathBuf;
use std::time::Duration;

use crate::error::CliError;
use crate::stdout;
use gps_reproduce::slurm::Resources;
use gps_reproduce::{Executor, ReproduceArgs, SlurmRun};

/// Train and evaluate every method on every task and write the paper's tables, figure and
/// claim checks (Markdown, CSV, JSON, SVG).
#[derive(Args)]
pub struct ReproduceCli {
    /// Output folder. Started again with the same folder and settings, reproduce keeps
    /// the finished jobs and resumes the others. With --slurm it must be on a filesystem the
    /// compute nodes share.
    #[arg(long, default_value = "runs/reproduce")]
    out: PathBuf,
    /// Samples per placement (default 10; 2 with --quick).
    #[arg(long)]
    samples: Option<usize>,
    /// One training iteration per run and few samples: checks the pipeline in minutes.
    #[arg(long)]
    quick: bool,
    /// Replace the contents of an existing output folder instead of resuming it.
    #[arg(long)]
    force: bool,
    /// Base seed of the evaluation samples.
    #[arg(long, default_value_t = 1000)]
    seed: u64,
    /// Training seeds, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = gps_reproduce::DEFAULT_SEEDS)]
    seeds: Vec<u64>,
    /// Tasks, comma-separated (default: valve,abacus,bottle): the report then has
    /// these tasks' tables and claims only.
    #[arg(long, value_delimiter = ',')]
    tasks: Vec<String>,
    /// Jobs (trainings and evaluations) run at once, each in its own process (default:
    /// the number of cores).
    #[arg(long, conflicts_with = "slurm")]
    jobs: Option<usize>,
    /// Run only job K of the plan saved in --out (what each of the pool's worker
    /// processes and each Slurm array task runs), and write its outcome into OUT/jobs/.
    #[arg(long, value_name = "K", conflicts_with_all = ["slurm", "collect", "resubmit_failed"])]
    job: Option<usize>,
    /// Run the jobs as a Slurm array job: write OUT/slurm/reproduce.sbatch and the job table
    /// OUT/slurm/jobs.tsv, submit it with sbatch, wait for it, and write the report.
    #[arg(long)]
    slurm: bool,
    /// Slurm partition of the array tasks (default: the cluster's default partition).
    #[arg(long)]
    partition: Option<String>,
    /// CPUs per array task (sbatch --cpus-per-task).
    #[arg(long)]
    cpus_per_task: Option<u32>,
    /// Memory per array task (sbatch --mem, e.g. 4G).
    #[arg(long)]
    mem: Option<String>,
    /// Time limit per array task (sbatch --time, e.g. 02:00:00).
    #[arg(long)]
    time: Option<String>,
    /// With --slurm: return after submitting; `reproduce --collect` writes the report later.
    #[arg(long)]
    no_wait: bool,
    /// With --slurm: write the script and the job table, submit nothing.
    #[arg(long)]
    dry_run: bool,
    /// Seconds between two looks at the Slurm queue while waiting.
    #[arg(long, default_value_t = 10.0)]
    poll_seconds: f64,
    /// Write the report of the reproduce in --out from the jobs finished so far (after
    /// --slurm --no-wait), listing the others as failed.
    #[arg(long, conflicts_with_all = ["slurm", "resubmit_failed"])]
    collect: bool,
    /// Submit again to Slurm, as a new array job, the jobs of the reproduce in --out that
    /// have no outcome (failed or never ran), then wait and report as --slurm does.
    #[arg(long, conflicts_with = "slurm")]
    resubmit_failed: bool,
    /// Run the study of this sweep file (TOML: tasks, methods, seeds, config overrides and a
    /// grid of config values) instead of the paper's reproduce: every grid point at every
    /// seed, locally or with --slurm, with a table of results per grid point (OUT/sweep.md).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["tasks", "seeds", "samples", "quick", "seed", "job", "collect", "resubmit_failed"])]
    sweep: Option<PathBuf>,
    /// Run the upper bound per placement instead of the paper's reproduce: at every
    /// validation and test placement of --tasks (default valve,bottle), the paper's method
    /// trained at that placement alone, its noise-free controller and its policy evaluated
    /// there (OUT/local_bound.md). A row of its own: no claim, no setting is chosen by it.
    #[arg(long, conflicts_with_all = ["sweep", "job", "collect", "resubmit_failed"])]
    local_bound: bool,
    /// No progress display.
    #[arg(long)]
    quiet: bool,
}

impl ReproduceCli {
    /// The Slurm resources given on the command line, if any was.
    fn resources(&self) -> Option<Resources> {
        let r = Resources {
            partition: self.partition.clone(),
            cpus_per_task: self.cpus_per_task,
            mem: self.mem.clone(),
            time: self.time.clone(),
        };
        (r != Resources::default()).then_some(r)
    }

    /// The Slurm settings, after checking that the Slurm-only options come with a Slurm mode.
    fn slurm_run(&self) -> Result<SlurmRun, CliError> {
        let slurm_mode = self.slurm || self.resubmit_failed;
        let given = [
            ("--partition", self.partition.is_some()),
            ("--cpus-per-task", self.cpus_per_task.is_some()),
            ("--mem", self.mem.is_some()),
            ("--time", self.time.is_some()),
            ("--no-wait", self.no_wait),
            ("--dry-run", self.dry_run),
        ];
        if let Some((flag, _)) = given.iter().find(|(_, g)| *g && !slurm_mode) {
            return Err(CliError::Usage(format!(
                "{flag}: only with --slurm or --resubmit-failed"
            )));
        }
        // They become `#SBATCH` lines of the script: one word each, nothing that could end
        // the line or the option.
        for (flag, value, example) in [
            ("--partition", &self.partition, "cpu"),
            ("--mem", &self.mem, "4G"),
            ("--time", &self.time, "02:00:00"),
        ] {
            if let Some(v) = value {
                if v.is_empty() || v.chars().any(|c| c.is_whitespace() || c.is_control()) {
                    return Err(CliError::Usage(format!(
                        "{flag}: expected one word as sbatch takes it (such as {example}), got {v:?}"
                    )));
                }
            }
        }
        if self.cpus_per_task == Some(0) {
            return Err(CliError::Usage(
                "--cpus-per-task: expected at least 1".into(),
            ));
        }
        if !(self.poll_seconds.is_finite() && self.poll_seconds > 0.0) {
            return Err(CliError::Usage(format!(
                "--poll-seconds: expected a positive number of seconds, got {}",
                self.poll_seconds
            )));
        }
        let resources = match self.resources() {
            Some(r) => Some(r),
            // --slurm always writes its script; a resubmission keeps the one it finds.
            None if self.slurm => Some(Resources::default()),
            None => None,
        };
        Ok(SlurmRun {
            resources,
            wait: (!self.no_wait).then(|| Duration::from_secs_f64(self.poll_seconds)),
            dry_run: self.dry_run,
        })
    }
}

/// Runs `gps-cli reproduce` with these arguments.
pub fn run(cli: ReproduceCli) -> Result<(), CliError> {
    if let Some(k) = cli.job {
        return Ok(gps_reproduce::run_job(&cli.out, k)?);
    }
    let slurm = cli.slurm_run()?;
    if cli.collect {
        let summary = gps_reproduce::collect(&cli.out)?;
        return stdout::write(&summary.closing_line(&cli.out)?);
    }
    if cli.resubmit_failed {
        let finished = gps_reproduce::resubmit_failed(&cli.out, &slurm, cli.quiet)?;
        return stdout::write(&finished.closing_line(&cli.out)?);
    }
    let executor = if cli.slurm {
        Executor::Slurm(slurm)
    } else {
        Executor::Local {
            jobs: cli.jobs.unwrap_or_else(|| {
                std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
            }),
        }
    };
    let finished = gps_reproduce::run(&ReproduceArgs {
        out: cli.out.clone(),
        samples: cli.samples,
        quick: cli.quick,
        force: cli.force,
        seed: cli.seed,
        seeds: cli.seeds,
        tasks: cli.tasks,
        sweep: cli.sweep,
        local_bound: cli.local_bound,
        executor,
        quiet: cli.quiet,
    })?;
    stdout::write(&finished.closing_line(&cli.out)?)
}
