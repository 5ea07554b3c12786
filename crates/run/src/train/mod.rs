//! `gps-cli train`: guided policy search with demonstration selection on the simulated hand.

mod logging;
pub mod state;

use std::path::{Path, PathBuf};
use std::time::Instant;

use gps::seeds::{derive, Stream};
use gps::{ConditionState, Timings};
use gps_policy::{HandRelative, PolicyNetwork};
use indicatif::{ProgressBar, ProgressStyle};
use lfd_core::demo_targets::DemoTargets;
use lfd_core::dynamics_fit::GmmPriorConfig;
use lfd_core::{BlockKind, Environment, LinearGaussianController};
use serde::Serialize;

use crate::atomic::write_atomic;
use crate::config::{Observation, Selection, TrainConfig};
use crate::demos::load_demos;
use crate::error::{Because, RunError};
use crate::run_lock::RunLock;
use crate::runlog;
use state::{TrainState, CHECKPOINT_FORMAT_VERSION};

/// One training run to start or resume into `out`: what `gps-cli train`'s arguments ask for
/// (converted once from its clap struct) and what each reproduce job builds directly.
pub struct TrainRequest {
    pub task: hand_sim::Task,
    pub config_file: Option<PathBuf>,
    pub seed: Option<u64>,
    pub iterations: Option<usize>,
    pub out: PathBuf,
    pub resume: bool,
    pub force: bool,
    pub quiet: bool,
    /// Stop after this many iterations of this invocation (the run stays resumable).
    pub stop_after: Option<usize>,
    /// Keep every iteration's checkpoint; by default only the newest one stays (the one
    /// `--resume` continues from; after the last iteration, the final one).
    pub keep_checkpoints: bool,
}

/// Per-iteration timings and the run's totals (`summary.json`, and `--json` output).
#[derive(Debug, Clone, Serialize)]
pub struct TrainSummary {
    pub task: hand_sim::Task,
    pub run: String,
    /// The trained conditions (key `conditions`), in the order of each iteration's `mean_cost`.
    pub conditions: Vec<String>,
    pub completed_iterations: usize,
    pub wall_seconds: f64,
    pub peak_memory_bytes: Option<u64>,
    pub iterations: Vec<IterationSummary>,
}

#[derive(Debug, Clone, Serialize)]
pub struct IterationSummary {
    pub iteration: usize,
    pub mean_cost: Vec<f64>,
    /// null when the iteration did not update the policy.
    pub policy_loss: Option<f64>,
    pub seconds: Timings,
}

/// The effective configuration of a `train` invocation.
pub fn effective_config(args: &TrainRequest) -> Result<TrainConfig, RunError> {
    let mut config = TrainConfig::load(args.task, args.config_file.as_deref())?;
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    if let Some(k) = args.iterations {
        config.iterations = k;
    }
    config.validate().map_err(|message| RunError::Config {
        file: "command line".into(),
        message,
    })?;
    Ok(config)
}

/// Peak resident memory of this process (VmHWM), where the platform tells it.
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

fn initial_state(
    config: &TrainConfig,
    scene: &hand_sim::Scene,
    train_conditions: &[usize],
) -> Result<TrainState, RunError> {
    let layout = scene.layout();
    let (horizon, dx, du) = (scene.horizon(), layout.state_dim(), layout.action_dim());
    let numerics = |context: &str| {
        let context = context.to_string();
        move |source| RunError::Numerics { context, source }
    };
    let prior_config = GmmPriorConfig {
        min_samples_per_cluster: config.dynamics.min_samples_per_cluster,
        max_clusters: config.dynamics.max_clusters,
        max_samples: config.dynamics.max_trajectories,
        strength: config.dynamics.strength,
        ..GmmPriorConfig::default()
    };
    let (means, variances) = config
        .controller
        .schedule(horizon, scene.control_rate_hz(), du)
        .map_err(|message| RunError::Config {
            file: "the run's configuration".into(),
            message,
        })?;
    let conditions = train_conditions
        .iter()
        .map(|&c| {
            let controller = LinearGaussianController::open_loop_per_step(dx, &means, &variances)
                .map_err(numerics("initial controller"))?;
            let name = scene.conditions()[c].name.clone();
            let weight = config.badmm.initial_policy_weight;
            ConditionState::new(c, name, controller, weight, &prior_config)
                .map_err(numerics("initial condition state"))
        })
        .collect::<Result<Vec<_>, RunError>>()?;
    let hand_relative = match config.policy.observation {
        Observation::State => None,
        Observation::HandRelative => {
            let markers = layout.block(BlockKind::MarkerPositions);
            let mount = layout.block(BlockKind::Mount);
            match (markers, mount) {
                (Some(m), Some(h)) if h.len() >= 3 => Some(HandRelative {
                    marker_positions_start: m.start,
                    markers: m.len() / 3,
                    mount_start: h.start,
                }),
                _ => {
                    return Err(RunError::Config {
                        file: "config".into(),
                        message: "key `policy.observation`: \"hand_relative\" needs marker positions and a 3-D mount in the state".into(),
                    })
                }
            }
        }
    };
    let network = PolicyNetwork::new(
        dx,
        du,
        &config.policy.hidden,
        derive(config.seed, Stream::PolicyInit, 0, 0, 0),
        config.policy.device,
        hand_relative,
    )?
    .with_trainer(config.policy.trainer);
    Ok(TrainState {
        format_version: CHECKPOINT_FORMAT_VERSION,
        config: config.clone(),
        physics: scene.params().clone(),
        completed_iterations: 0,
        conditions,
        policy: network.snapshot().clone(),
        policy_normalised: false,
    })
}

/// Whether a run saved with config `a` may be resumed with config `b`: they agree in
/// everything but the number of iterations, which a resumed run may raise to extend it, and
/// `[log]`, which changes what `run.mcap` keeps, never a number of the training (the new
/// `[log]` applies to the iterations still to run; those already logged stay as they were).
fn same_training(a: &TrainConfig, b: &TrainConfig) -> bool {
    let mut a = a.clone();
    a.iterations = b.iterations;
    a.log = b.log;
    a == *b
}

/// Checks that a run can be resumed with `config`: the config saved in the folder must be the
/// same apart from `iterations`, which may be raised to extend the run but not set below the
/// `completed` iterations, and `[log]`, which then applies to the remaining iterations
/// ([`same_training`]). Reads only.
fn check_resumable(out: &Path, config: &TrainConfig, completed: usize) -> Result<(), RunError> {
    let config_path = out.join("config.toml");
    let saved = std::fs::read_to_string(&config_path).map_err(|e| {
        RunError::file(
            &config_path,
            Because::aside("cannot resume: no saved config", e),
        )
    })?;
    if saved == config.to_toml() {
        return Ok(());
    }
    if !same_training(&saved_config(out)?, config) {
        return Err(RunError::file(
            &config_path,
            "cannot resume: the effective config differs from the one this run was started with",
        ));
    }
    if config.iterations < completed {
        return Err(RunError::file(
            &config_path,
            format!(
                "cannot resume with key `iterations` = {}: the run has completed {completed}",
                config.iterations
            ),
        ));
    }
    Ok(())
}

/// Refuses to resume a checkpoint sampled with other physics than this build's: the run
/// would continue on a different simulator and no longer equal an uninterrupted one.
fn check_same_physics(
    out: &Path,
    state: &TrainState,
    physics: &hand_sim::HandParams,
) -> Result<(), RunError> {
    let differences = state::physics_differences(&state.physics, physics);
    if differences.is_empty() {
        return Ok(());
    }
    Err(RunError::file(
        state::checkpoint_path(out, state.completed_iterations.saturating_sub(1)),
        format!(
            "cannot resume: the checkpoint was sampled with other physics than this build's \
             (field `physics`: {}); train again with --force",
            differences.join(", ")
        ),
    ))
}

/// Takes the output folder for this process ([`crate::run_lock`]) before anything in it is
/// read or written; a fresh run creates the folder first. A resumed run whose folder does not
/// exist takes no lock: it fails on the missing config without creating anything.
fn lock_output(args: &TrainRequest) -> Result<Option<RunLock>, RunError> {
    let out = &args.out;
    if args.resume && !out.is_dir() {
        return Ok(None);
    }
    std::fs::create_dir_all(out).map_err(|e| RunError::file_because(out, "cannot create", e))?;
    RunLock::acquire(out).map(Some)
}

/// Prepares the output folder: a new run needs an absent or empty folder (or `--force`); a
/// resumed run (checked by [`check_resumable`]) keeps its folder and saves the config, whose
/// `iterations` may have been raised.
fn prepare_output(args: &TrainRequest, config_text: &str) -> Result<(), RunError> {
    let out = &args.out;
    let config_path = out.join("config.toml");
    if args.resume {
        return write_atomic(&config_path, config_text.as_bytes());
    }
    let non_empty = std::fs::read_dir(out)
        .map(|mut d| d.any(|e| e.is_ok_and(|e| e.file_name() != crate::run_lock::LOCK_FILE)))
        .unwrap_or(false);
    if non_empty {
        if !args.force {
            return Err(RunError::file(
                out,
                "output folder exists and is not empty (use --force to overwrite or --resume to continue)",
            ));
        }
        // Everything an earlier run or its evaluation wrote, so that nothing of it is taken
        // for this run's.
        for sub in ["checkpoints", "log", "eval", "plots"] {
            let p = out.join(sub);
            if p.exists() {
                std::fs::remove_dir_all(&p).map_err(|e| RunError::file(&p, e))?;
            }
        }
        for file in ["run.mcap", "policy.json", "summary.json", "config.toml"] {
            let p = out.join(file);
            if p.exists() {
                std::fs::remove_file(&p).map_err(|e| RunError::file(&p, e))?;
            }
        }
    }
    std::fs::create_dir_all(out).map_err(|e| RunError::file_because(out, "cannot create", e))?;
    write_atomic(&config_path, config_text.as_bytes())
}

fn progress_bar(quiet: bool, iterations: usize, done: usize) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(iterations as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} iteration {pos}/{len} [{bar:30}] {msg} (elapsed {elapsed}, ETA {eta})",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_position(done as u64);
    bar
}

/// Runs `gps-cli train`: the checked inputs (`TrainInputs::load`), the run folder taken and
/// prepared with the state to continue from (`open_run`), then gps's iterations, each
/// written out (`save_iteration`), then `summary.json` and the plots (`finish_run`).
pub fn run(args: &TrainRequest) -> Result<TrainSummary, RunError> {
    let started = Instant::now();
    let inputs = TrainInputs::load(args)?;
    let (config, scene) = (&inputs.config, &inputs.scene);
    let (_lock, mut state, mut log) = open_run(args, &inputs)?;
    let mut network =
        PolicyNetwork::from_snapshot(&state.policy, config.policy.device, state.policy_normalised)?
            .with_trainer(config.policy.trainer);
    let settings = config.gps_settings();
    let problem = gps::Problem {
        environment: scene,
        targets: &inputs.targets,
        settings: &settings,
    };
    let demo_names: Vec<String> = inputs.demos.iter().map(|d| d.name.clone()).collect();
    let bar = progress_bar(args.quiet, config.iterations, state.completed_iterations);
    let mut summaries = Vec::new();
    let mut ran = 0;
    while state.completed_iterations < config.iterations {
        if args.stop_after.is_some_and(|s| ran >= s) {
            break;
        }
        let k = state.completed_iterations;
        let outcome =
            gps::run_iteration(&problem, &mut state.conditions, &mut network, k, |phase| {
                bar.set_message(format!(
                    "{phase}, {} conditions x {} samples",
                    inputs.train_conditions.len(),
                    config.samples.per_condition
                ));
            })?;
        state.policy = network.snapshot().clone();
        state.policy_normalised = network.is_normalised();
        state.completed_iterations = k + 1;
        save_iteration(args, &inputs, &state, &outcome, k, &demo_names, &mut log)?;
        let line = logging::summary_line(&state, &outcome, k, config.iterations);
        bar.inc(1);
        show_line(&bar, args.quiet, line);
        summaries.push(IterationSummary {
            iteration: k,
            mean_cost: outcome.conditions.iter().map(|c| c.mean_cost).collect(),
            policy_loss: outcome.policy_loss,
            seconds: outcome.seconds,
        });
        ran += 1;
    }
    bar.finish_and_clear();
    finish_run(args, config, &state, started, summaries)
}

/// What a run trains on, checked before the output folder is touched: the effective config,
/// the scene, the scene indices of the trained conditions, and the configured demonstrations
/// with their targets.
struct TrainInputs {
    config: TrainConfig,
    scene: hand_sim::Scene,
    train_conditions: Vec<usize>,
    demos: Vec<lfd_core::Demo>,
    targets: DemoTargets,
}

impl TrainInputs {
    fn load(args: &TrainRequest) -> Result<TrainInputs, RunError> {
        let config = effective_config(args)?;
        let scene = hand_sim::Scene::new(config.task, hand_sim::HandParams::default())
            .map_err(RunError::simulator)?;
        let train_conditions =
            crate::conditions::scene_indices(&scene, &config.conditions, config.local_bound)?;
        let demos = scaled_demos(&config, &scene)?;
        let targets = DemoTargets::from_demos(&demos).map_err(|source| RunError::Numerics {
            context: "demonstrations".into(),
            source,
        })?;
        Ok(TrainInputs {
            config,
            scene,
            train_conditions,
            demos,
            targets,
        })
    }
}

/// The configured demonstrations (only the selected one under `Selection::Single`), each
/// tracking covariance multiplied by `demos.tracking_scale`: a larger scale widens the
/// targets d_i the controllers are pulled towards.
fn scaled_demos(
    config: &TrainConfig,
    scene: &hand_sim::Scene,
) -> Result<Vec<lfd_core::Demo>, RunError> {
    let files: Vec<String> = match config.demos.selection {
        Selection::Single { demo } => vec![config.demos.files[demo].clone()],
        _ => config.demos.files.clone(),
    };
    let mut demos = load_demos(&files, config.task, scene.layout(), scene.horizon())?;
    for demo in &mut demos {
        for row in &mut demo.tracking_covariance {
            for v in row {
                *v *= config.demos.tracking_scale;
            }
        }
    }
    Ok(demos)
}

/// Takes the run lock, reads what a resumed run continues from (the newest checkpoint and
/// the log of its iterations), and only then writes: the prepared folder with the config,
/// the lock's holder, and the removal of checkpoints older than the newest. Returns the lock
/// (held until the run ends), the state to continue from and the log so far.
fn open_run(
    args: &TrainRequest,
    inputs: &TrainInputs,
) -> Result<(Option<RunLock>, TrainState, runlog::McapLog), RunError> {
    let (config, scene) = (&inputs.config, &inputs.scene);
    // Checked input first, so that bad input leaves no folder behind; then the lock, before
    // the folder is read (a checkpoint to resume) or written.
    let lock = lock_output(args)?;
    let mut state = starting_state(args, inputs)?;
    // The log of the completed iterations, read before anything is written, so that a
    // corrupted run.mcap leaves the folder as it was. (A folder of an earlier version, with
    // log segments, is converted here: `runlog::McapLog::resume`.)
    let completed = state.completed_iterations;
    let log = if args.resume {
        let end = logging::iteration_start_ns(scene, completed);
        runlog::McapLog::resume(&args.out, completed, end)?
    } else {
        runlog::McapLog::default()
    };
    prepare_output(args, &config.to_toml())?;
    if let Some(lock) = &lock {
        lock.record_holder(&args.out)?;
    }
    // A resumed run killed after writing a checkpoint but before removing the one before it.
    if !args.keep_checkpoints && state.completed_iterations > 0 {
        state::remove_older_checkpoints(&args.out, state.completed_iterations - 1)?;
    }
    // What a resume may change (`same_training`): the checkpoints from here on record it.
    state.config.iterations = config.iterations;
    state.config.log = config.log;
    Ok((lock, state, log))
}

/// The state a run starts from: with `--resume` the newest checkpoint (checked against the
/// saved config and this build's physics), else, or when there is none, the initial state.
/// Either way its config must equal the effective one apart from `iterations` and `[log]`
/// ([`same_training`]).
fn starting_state(args: &TrainRequest, inputs: &TrainInputs) -> Result<TrainState, RunError> {
    let (config, scene) = (&inputs.config, &inputs.scene);
    let state = if args.resume {
        match TrainState::load_latest(&args.out)? {
            Some(s) => s,
            None => initial_state(config, scene, &inputs.train_conditions)?,
        }
    } else {
        initial_state(config, scene, &inputs.train_conditions)?
    };
    if args.resume {
        check_resumable(&args.out, config, state.completed_iterations)?;
        check_same_physics(&args.out, &state, scene.params())?;
    }
    if !same_training(&state.config, config) {
        return Err(RunError::file(
            &args.out,
            "cannot resume: the checkpoint was written with a different config",
        ));
    }
    Ok(state)
}

/// Writes iteration k (section 7 of docs/design.md), each file atomically: the log first
/// (without the rollout topics in an iteration `[log]` does not keep them for),
/// then the checkpoint, so that run.mcap always holds the newest checkpoint's iterations
/// (and one more if the run is killed between the two; resume drops it); then the
/// checkpoints before it are removed (unless kept) and `policy.json` is written.
fn save_iteration(
    args: &TrainRequest,
    inputs: &TrainInputs,
    state: &TrainState,
    outcome: &logging::IterationOutcome,
    k: usize,
    demo_names: &[String],
    log: &mut runlog::McapLog,
) -> Result<(), RunError> {
    let config = &inputs.config;
    let rollouts = config.log.keeps_rollouts(k, config.iterations);
    let records =
        logging::iteration_records(&inputs.scene, state, outcome, k, demo_names, rollouts);
    log.extend(&records)?;
    let level = if k + 1 == config.iterations {
        runlog::Level::Final
    } else {
        runlog::Level::DuringRun
    };
    log.write(&runlog::mcap_path(&args.out), level)?;
    state.save(&args.out)?;
    if !args.keep_checkpoints {
        state::remove_older_checkpoints(&args.out, k)?;
    }
    let policy_text =
        serde_json::to_vec_pretty(&state.policy).map_err(RunError::json("the policy"))?;
    write_atomic(&args.out.join("policy.json"), &policy_text)
}

/// An iteration's summary line: nowhere with `--quiet`, on stderr without a visible bar,
/// else above the bar.
fn show_line(bar: &ProgressBar, quiet: bool, line: String) {
    if quiet {
    } else if bar.is_hidden() {
        eprintln!("{line}");
    } else {
        bar.println(line);
    }
}

/// After the loop: `summary.json` with this invocation's iterations, and the plots from
/// run.mcap when any iteration is complete.
fn finish_run(
    args: &TrainRequest,
    config: &TrainConfig,
    state: &TrainState,
    started: Instant,
    summaries: Vec<IterationSummary>,
) -> Result<TrainSummary, RunError> {
    let summary = TrainSummary {
        task: config.task,
        run: args.out.display().to_string(),
        conditions: config.conditions.clone(),
        completed_iterations: state.completed_iterations,
        wall_seconds: started.elapsed().as_secs_f64(),
        peak_memory_bytes: peak_memory_bytes(),
        iterations: summaries,
    };
    let text =
        serde_json::to_vec_pretty(&summary).map_err(RunError::json("the training summary"))?;
    write_atomic(&args.out.join("summary.json"), &text)?;
    if state.completed_iterations > 0 {
        crate::run_plots::write_plots(&args.out)?;
    }
    Ok(summary)
}

/// Reads a run folder's saved config (for eval and `--resume`), upgraded from the format it
/// was saved in ([`crate::saved_config`]).
pub fn saved_config(run: &Path) -> Result<TrainConfig, RunError> {
    let path = run.join("config.toml");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| RunError::file_because(&path, "not a training run", e))?;
    crate::saved_config::SavedConfig::from_toml(&text).map_err(|e| RunError::file(&path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::num::NonZeroUsize;

    /// A resume may raise `iterations` and change `[log]`, in the saved `config.toml` and in
    /// a checkpoint's config alike (both are compared by `same_training`); any other
    /// difference, with or without one in `[log]`, is refused with the error of before.
    #[test]
    fn a_resume_may_change_log_but_nothing_else_that_trains() {
        let dir = tempfile::tempdir().unwrap();
        let saved = TrainConfig::load(hand_sim::Task::Valve, None).unwrap();
        std::fs::write(dir.path().join("config.toml"), saved.to_toml()).unwrap();
        let mut log_only = saved.clone();
        log_only.log.rollouts_every = NonZeroUsize::new(3).unwrap();
        log_only.iterations += 5;
        assert!(same_training(&saved, &log_only));
        check_resumable(dir.path(), &log_only, 2).unwrap();

        let mut seed = log_only.clone();
        seed.seed += 1;
        let mut samples = saved.clone();
        samples.samples.per_condition += 1;
        for other in [seed, samples] {
            assert!(!same_training(&saved, &other));
            let message = check_resumable(dir.path(), &other, 2)
                .unwrap_err()
                .to_string();
            assert!(
                message.contains("config.toml")
                    && message.contains(
                        "cannot resume: the effective config differs from the one this run \
                         was started with"
                    ),
                "{message}"
            );
        }
    }
}
