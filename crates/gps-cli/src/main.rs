//! gps-cli: learn dexterous manipulation for a soft robot hand from object-centric
//! demonstrations by guided policy search (Gupta, Eppner, Levine, Abbeel, IROS 2016).
//!
//! Arguments are parsed once into typed settings here; `train`, `eval`, `plot` and
//! `reproduce` hand them to the library crates (gps-run's `TrainRequest`, gps-eval's
//! `EvalArgs` and `HandDesignedArgs`, gps-reproduce's `ReproduceArgs`), while `import-demo`
//! is still a module of the binary.

mod cli_values;
mod error;
mod import_demo;
mod reproduce_args;
mod stdout;

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

use error::CliError;
use gps_eval::{baselines, eval, method};

#[derive(Parser)]
#[command(
    name = "gps-cli",
    version,
    about = "Guided policy search for a soft robot hand from object-centric demonstrations"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Learn a neural-network policy for a task from its demonstrations, on the simulator.
    Train(TrainCli),
    /// Evaluate a trained policy (--run) or a hand-designed baseline (--method) from the
    /// task's placements and write a report.
    Eval {
        #[arg(long, value_parser = cli_values::task())]
        task: hand_sim::Task,
        /// The training run's output folder.
        #[arg(long, required_unless_present = "method", conflicts_with = "method")]
        run: Option<PathBuf>,
        /// A hand-designed open-loop baseline instead of a trained run: hand_designed (valve,
        /// bottle), hand_designed_1 or hand_designed_2 (abacus: index or middle finger).
        #[arg(long)]
        method: Option<method::Method>,
        /// With --method: play this open-loop sequence of the task instead (valve ring,
        /// middle; abacus index, middle; bottle grasp).
        #[arg(long, requires = "method")]
        sequence: Option<String>,
        /// Samples per placement, each with its own seed.
        #[arg(long, default_value_t = 10)]
        samples: usize,
        /// Which placements: train, extra_train, validation, test, all, or a comma list of
        /// them (settings are chosen on train,extra_train,validation; test is for the report).
        #[arg(long, default_value = "test", conflicts_with = "offsets")]
        placements: eval::PlacementSet,
        /// The generalization curve instead: place the hand at each offset along the task's
        /// placement axis (valve: the wrist along the lever; bottle: the bottle along the
        /// palm), as START:STOP:STEP in cm (e.g. -4.5:4.5:0.5) or a comma list
        /// (--offsets=-3.25,0.75); writes generalization.svg beside the report.
        #[arg(long, allow_hyphen_values = true)]
        offsets: Option<eval::Offsets>,
        /// A diagnostic: vent these chambers (a comma list of index, middle, ring, little,
        /// thumb_abduction, thumb_base, thumb_distal) whatever the policy commands.
        #[arg(long)]
        vent: Option<eval::VentedChambers>,
        /// Report folder (default: RUN/eval).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the report as one JSON object.
        #[arg(long)]
        json: bool,
        #[arg(long, default_value_t = 1000)]
        seed: u64,
        /// Also write each rollout's actions, observed pressures and marker positions per
        /// step, and the simulator's signed measures, to OUT/traces/<placement>_<sample>.json,
        /// and a self-contained page that plays the rollout in 3D beside it (.html).
        #[arg(long)]
        trace: bool,
    },
    /// Train and evaluate every method on every task and write the paper's tables, figure
    /// and claim checks (Markdown, CSV, JSON, SVG), locally or as a Slurm array job.
    Reproduce(reproduce_args::ReproduceCli),
    /// Draw a training run's learning curves and correspondence weights (SVG) into
    /// RUN/plots/ (also done at the end of every `train`).
    Plot {
        /// The run folder (as written by `train`).
        run: PathBuf,
    },
    /// Turn a motion-capture recording (C3D or CSV) into a demonstration for a task.
    ImportDemo(import_demo::ImportArgs),
}

// `gps-cli train`'s arguments: the `gps_run::TrainRequest` they make (`TrainCli::request`),
// and what to print. (A plain comment: clap would take a doc comment for the command's help.)
#[derive(Args)]
struct TrainCli {
    #[arg(long, value_parser = cli_values::task())]
    task: hand_sim::Task,
    /// A TOML file overriding any field of the task's preset.
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long)]
    seed: Option<u64>,
    /// Number of outer iterations (overrides the config).
    #[arg(long)]
    iterations: Option<usize>,
    /// Output folder.
    #[arg(long, default_value = "runs/latest")]
    out: PathBuf,
    /// Continue from the output folder's last complete checkpoint.
    #[arg(long, conflicts_with = "force")]
    resume: bool,
    /// Overwrite an existing output folder.
    #[arg(long)]
    force: bool,
    /// No progress bar and no per-iteration lines.
    #[arg(long)]
    quiet: bool,
    /// Print the run's summary (timings, peak memory) as JSON at the end.
    #[arg(long)]
    json: bool,
    /// Print the full effective configuration as TOML and exit.
    #[arg(long)]
    print_config: bool,
    /// Stop after this many iterations of this invocation; the run can be resumed.
    #[arg(long)]
    stop_after: Option<usize>,
    /// Keep every iteration's checkpoint (by default only the newest one stays, about
    /// 9 MB for the valve).
    #[arg(long)]
    keep_checkpoints: bool,
}

impl TrainCli {
    /// The training run these arguments ask for.
    fn request(&self) -> gps_run::TrainRequest {
        gps_run::TrainRequest {
            task: self.task,
            config_file: self.config.clone(),
            seed: self.seed,
            iterations: self.iterations,
            out: self.out.clone(),
            resume: self.resume,
            force: self.force,
            quiet: self.quiet,
            stop_after: self.stop_after,
            keep_checkpoints: self.keep_checkpoints,
        }
    }
}

/// `gps-cli train`: prints the effective config, or trains and prints the summary (as JSON
/// with `--json`, as one line unless `--quiet`).
fn train(train: TrainCli) -> Result<(), CliError> {
    let args = train.request();
    if train.print_config {
        stdout::write(&gps_run::train::effective_config(&args)?.to_toml())?;
        return Ok(());
    }
    let summary = gps_run::train::run(&args)?;
    if train.json {
        stdout::write(&format!(
            "{}\n",
            serde_json::to_string(&summary).map_err(CliError::json("the training summary"))?
        ))?;
    } else if !train.quiet {
        stdout::write(&format!(
            "trained {} iterations in {:.1} s; policy at {}\n",
            summary.completed_iterations,
            summary.wall_seconds,
            args.out.join("policy.json").display()
        ))?;
    }
    Ok(())
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Train(args) => train(args),
        Command::Eval {
            task,
            run,
            method,
            sequence,
            samples,
            placements,
            offsets,
            vent,
            out,
            json,
            seed,
            trace,
        } => {
            let vent = vent.unwrap_or_default();
            let settings = eval::EvalSettings {
                samples,
                placements,
                offsets,
                seed,
                trace,
                vent,
            };
            let report = match (run, method) {
                (Some(run), _) => eval::run(&eval::EvalArgs {
                    task,
                    run,
                    out,
                    settings,
                })?,
                (None, Some(method)) => baselines::run_hand_designed(&baselines::HandDesignedArgs {
                    task,
                    method,
                    sequence,
                    settings,
                    out,
                })?,
                (None, None) => {
                    return Err(CliError::Usage(
                        "eval: give --run DIR (a trained run) or --method NAME (a hand-designed baseline)".into(),
                    ))
                }
            };
            if json {
                stdout::write(&format!(
                    "{}\n",
                    serde_json::to_string(&report)
                        .map_err(CliError::json("the evaluation report"))?
                ))?;
            } else {
                stdout::write(&eval::markdown(&report))?;
            }
            Ok(())
        }
        Command::Reproduce(args) => reproduce_args::run(args),
        Command::Plot { run } => {
            for path in gps_run::run_plots::write_plots(&run)? {
                stdout::write(&format!("{}\n", path.display()))?;
            }
            Ok(())
        }
        Command::ImportDemo(args) => import_demo::run(&args),
    }
}

fn main() -> ExitCode {
    gps_policy::libtorch_cpu::pin();
    gps_policy::libtorch_cpu::single_threaded();
    let cli = Cli::try_parse().unwrap_or_else(|e| {
        // --help and --version print and exit 0; a command line that does not parse exits
        // with clap's usage code.
        let code = if e.use_stderr() {
            error::exit_code::USAGE
        } else {
            error::exit_code::SUCCESS
        };
        let _ = e.print();
        std::process::exit(code.into())
    });
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gps-cli: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
