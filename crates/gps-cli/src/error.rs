//! The errors gps-cli reports to its user: each names the file or key and what was expected,
//! and keeps the error it comes from (I/O, JSON, the simulator, libtorch, the numerics) as its
//! source. A training run's, an evaluation's and a reproduce's errors are gps-run's
//! [`RunError`], gps-eval's [`EvalError`] and gps-reproduce's [`ReproduceError`], kept as they
//! are; the variants here are the command line's own.

use thiserror::Error;

use gps_eval::EvalError;
use gps_reproduce::ReproduceError;
use gps_run::RunError;

#[derive(Debug, Error)]
pub enum CliError {
    /// A training run's error (config, run folder, checkpoint, log, figures), as it is.
    #[error(transparent)]
    Run(#[from] RunError),
    /// An evaluation's error (its settings, the run it reads, its figures), as it is.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// A reproduce's error (its settings, a sweep file, its output folder, a worker, Slurm),
    /// as it is.
    #[error(transparent)]
    Reproduce(#[from] ReproduceError),
    /// A value on the command line is wrong; the message names the flag.
    #[error("{0}")]
    Usage(String),
    /// A motion-capture recording cannot be imported (mocap's error names the file).
    #[error("{0}")]
    Import(#[from] mocap::ImportError),
    /// Writing a result to standard output failed (a closed pipe is not an error).
    #[error("writing to standard output: {source}")]
    Stdout {
        #[source]
        source: std::io::Error,
    },
}

/// The process exit codes, one per kind of failure (README, "Exit codes").
pub mod exit_code {
    /// The command did what was asked.
    pub const SUCCESS: u8 = 0;
    /// Bad input the user can fix, named in the message: a value on the command line, a
    /// config key, a file or folder, a recording; also a reproduce whose failed jobs the
    /// report names (started again, it retries them).
    pub const BAD_INPUT: u8 = 1;
    /// The command line does not parse (clap's own code, before anything runs).
    pub const USAGE: u8 = 2;
    /// A failure while running on valid input: the simulator, the numerics, the policy
    /// network (libtorch), writing JSON, drawing a figure, a worker process.
    pub const RUNTIME: u8 = 3;
}

/// The exit code of a training run's error: its input (config, files) or its running.
fn run_exit_code(error: &RunError) -> u8 {
    match error {
        RunError::Config { .. }
        | RunError::ConfigSyntax { .. }
        | RunError::File { .. }
        | RunError::Demo(_) => exit_code::BAD_INPUT,
        RunError::Numerics { .. }
        | RunError::Simulator { .. }
        | RunError::Policy(_)
        | RunError::Json { .. }
        | RunError::Figure(_) => exit_code::RUNTIME,
    }
}

/// The exit code of an evaluation's error: a run's as [`run_exit_code`] says; a bad setting
/// or a file or folder is input to fix; a figure or page that failed to draw a runtime
/// failure.
fn eval_exit_code(error: &EvalError) -> u8 {
    match error {
        EvalError::Run(e) => run_exit_code(e),
        EvalError::Usage(_) | EvalError::Offsets { .. } | EvalError::Io { .. } => {
            exit_code::BAD_INPUT
        }
        EvalError::Figure { .. } | EvalError::TracePage { .. } => exit_code::RUNTIME,
    }
}

/// The exit code of a reproduce's error: a run's or an evaluation's as [`run_exit_code`] and
/// [`eval_exit_code`] say; a bad setting, sweep file or overlay, a file or folder of the output
/// folder and what Slurm answered are input to fix; a local worker process that cannot be
/// found or waited for, and a figure with nothing to draw, a runtime failure.
fn reproduce_exit_code(error: &ReproduceError) -> u8 {
    match error {
        ReproduceError::Run(e) => run_exit_code(e),
        ReproduceError::Eval(e) => eval_exit_code(e),
        ReproduceError::Usage(_)
        | ReproduceError::Tasks { .. }
        | ReproduceError::Sweep { .. }
        | ReproduceError::SweepKey { .. }
        | ReproduceError::GridPoint { .. }
        | ReproduceError::Overlay { .. }
        | ReproduceError::Io { .. }
        | ReproduceError::Corrupt { .. }
        | ReproduceError::SlurmCommand { .. }
        | ReproduceError::Slurm(_)
        | ReproduceError::SlurmBinary { .. }
        | ReproduceError::JobsFailed(_) => exit_code::BAD_INPUT,
        ReproduceError::Worker { .. } | ReproduceError::NothingToPlot { .. } => exit_code::RUNTIME,
    }
}

impl CliError {
    /// The exit code of the process that ends with this error: the one place that maps errors
    /// to [`exit_code`]s, so that scripts can tell input to fix from a run that broke down.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Run(e) => run_exit_code(e),
            CliError::Eval(e) => eval_exit_code(e),
            CliError::Reproduce(e) => reproduce_exit_code(e),
            CliError::Usage(_) | CliError::Import(_) => exit_code::BAD_INPUT,
            CliError::Stdout { .. } => exit_code::RUNTIME,
        }
    }

    /// For `map_err`: a JSON serialisation error while writing `what` ([`RunError::json`]).
    pub fn json(what: &'static str) -> impl FnOnce(serde_json::Error) -> Self {
        move |source| CliError::Run(RunError::json(what)(source))
    }

    /// A simulator error without further context ([`RunError::simulator`]).
    pub fn simulator(source: hand_sim::SimError) -> Self {
        CliError::Run(RunError::simulator(source))
    }
}
