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
//! Its modules form a chain, each using only those above it:
//!
//! - [`error`]: [`ReproduceError`]; [`verdicts`]: the claims checked at every seed;
//! - [`plan`]: the job table ([`plan::Plan`], [`plan::Job`], a sweep's [`plan::GridPoint`])
//!   and the output folder's [`plan::Layout`];
//! - [`summary`]: the types of `results.json`, which the report modules read;
//! - [`report`] (`report.md`, `measurements.csv`, the valve box plot), [`sweep_report`]
//!   (`sweep.md`), [`local_bound`] (the upper bound per placement: its grid points, its
//!   evaluation, `local_bound.md`);
//! - [`slurm`] (the batch script, `sbatch`), [`sweep`] (sweep files), [`job`] (one worker's
//!   job), [`pool`] (the local worker processes), [`queue`] (waiting on `squeue`);
//! - [`finish`]: the report step every way of running ends with;
//! - [`on_slurm`]: a plan on Slurm, `--resubmit-failed` and `--collect`;
//! - [`pipeline`]: [`run`] and [`run_job`], what gps-cli calls.
//!
//! Every fallible function returns [`ReproduceError`]. The crate sits on gps-eval (the
//! evaluations, the methods, the claims), gps-run (training, configs, atomic writes, figures)
//! and hand-sim; gps-cli builds on it.

pub mod error;
pub mod finish;
pub mod job;
pub mod local_bound;
pub mod on_slurm;
pub mod pipeline;
pub mod plan;
pub mod pool;
pub mod queue;
pub mod report;
pub mod slurm;
pub mod summary;
pub mod sweep;
pub mod sweep_report;
pub mod verdicts;

pub use error::ReproduceError;

/// The commit this build was made from, which a reproduce report names (`commit` of
/// `results.json` and the reports' Markdown): `git rev-parse --short HEAD` of the workspace's
/// checkout when it was compiled, with `-dirty` when a tracked source file differed from it,
/// or `unknown` when built without git or outside a checkout (a source tarball); set by
/// `build.rs`. It is the binary's, not the working folder's: a reproduce run from another
/// checkout, or from none, names the commit of the code that ran.
pub const BUILD_COMMIT: &str = env!("GPS_BUILD_COMMIT");
pub use finish::Finished;
pub use on_slurm::{collect, resubmit_failed, SlurmRun};
pub use pipeline::{
    job_config, run, run_job, Executor, ReproduceArgs, DEFAULT_SEEDS, QUICK_ITERATIONS,
    QUICK_SAMPLES,
};
pub use summary::{FailedJob, JobTiming, RanOn, ReproduceSummary};
