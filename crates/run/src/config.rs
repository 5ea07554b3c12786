//! The typed training configuration: a task preset shipped with the binary, with any field
//! overridden by the user's TOML file, parsed once and validated with errors that name the key.

use lfd_core::exploration_noise::NoiseSmoothing;
use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::error::RunError;

use gps_policy::{Device, Trainer};
use hand_sim::Task;

/// Everything a training run depends on, apart from the demonstrations' contents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub task: Task,
    pub seed: u64,
    /// K, the number of outer iterations.
    pub iterations: usize,
    /// The training placements that get a local controller, by name (see [`crate::conditions`];
    /// [`TrainConfig::load`] fills in every training placement when the key is absent, and so
    /// does [`crate::saved_config`] for a run saved before the key existed).
    pub conditions: Vec<String>,
    /// `local_bound = true`: the run is an upper bound at one held-out placement, not a method
    /// (see `reproduce --local-bound`): `conditions` must then name exactly one validation or
    /// test placement, which no other run may train at. Absent (and not written) otherwise.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub local_bound: bool,
    pub demos: DemoConfig,
    pub samples: SampleConfig,
    pub controller: ControllerConfig,
    pub trajectory: gps::TrajectorySettings,
    pub dynamics: DynamicsConfig,
    pub policy: PolicyConfig,
    pub badmm: BadmmConfig,
    /// `[algorithm]`: BADMM (the paper's; absent, and then not written) or MDGPS (see
    /// [`crate::algorithm`]).
    #[serde(default, skip_serializing_if = "AlgorithmConfig::is_default")]
    pub algorithm: AlgorithmConfig,
    /// `[log]`: which iterations keep their rollout topics in `run.mcap` (see
    /// [`crate::log_settings`]); absent, and then not written, for every iteration.
    #[serde(default, skip_serializing_if = "LogSettings::is_default")]
    pub log: LogSettings,
}

pub use crate::algorithm::AlgorithmConfig;
pub use crate::log_settings::LogSettings;

/// `[demos]`: the demonstrations and how controllers are matched to them (see
/// [`crate::demo_selection`] for the table's keys and their checks).
pub use crate::demo_selection::{DemoConfig, Selection};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleConfig {
    /// N, rollouts of each controller per iteration.
    pub per_condition: usize,
    /// Noise-free rollouts of the current policy per condition and iteration (from the
    /// second iteration on). Their states join the policy's regression data, labelled with
    /// the controller's action there (DAgger-style, beyond the paper's BADMM, which regresses
    /// on controller samples only): the policy then learns to act like the controller on the
    /// states it visits itself, not only on the controller's noisy samples. 0 turns it off.
    #[serde(default)]
    pub policy_rollouts: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// Variance of the initial controllers' zero-gain Gaussian actions.
    pub initial_variance: f64,
    /// Mean of the initial controllers' actions: one number for every chamber, or one per
    /// chamber in the hand's order (index, middle, ring, little, thumb abduction, thumb base,
    /// thumb distal).
    pub initial_mean: InitialMean,
    /// σ, in control steps, of the Gaussian filter over time applied to the exploration noise
    /// of the controllers' training samples (the public GPS code's `smooth_noise_var`, the
    /// paper's bottle): temporally coherent noise. 0, the default, is per-step independent
    /// noise drawn by the simulator, as without this key.
    #[serde(default)]
    pub smooth_noise_sigma: f64,
    /// Rescale the smoothed noise of every chamber to unit variance over the episode (GPS's
    /// `smooth_noise_renormalize`, true by default as there).
    #[serde(default = "default_true")]
    pub smooth_noise_renormalize: bool,
    // Kept last: TOML writes this array of tables after the plain keys.
    /// Later phases of the initial controllers, in order of start time: from `from_s` on, the
    /// mean and variance are the phase's. None by default (one phase for the whole episode).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub phases: Vec<ControllerPhase>,
}

fn default_true() -> bool {
    true
}

/// `[[controller.phases]]`: from `from_s` seconds on, the initial controllers' actions have
/// mean `mean` and variance `variance`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerPhase {
    pub from_s: f64,
    pub mean: InitialMean,
    pub variance: f64,
}

impl ControllerConfig {
    /// The smoothing of the training samples' exploration noise, None when σ is 0 (off).
    pub fn noise_smoothing(&self) -> Option<NoiseSmoothing> {
        (self.smooth_noise_sigma > 0.0).then_some(NoiseSmoothing {
            sigma_steps: self.smooth_noise_sigma,
            renormalize: self.smooth_noise_renormalize,
        })
    }

    /// The initial controllers' mean action and variance at every control step t of an
    /// episode of `horizon` steps at `rate_hz`: those of the last phase with from_s ≤ t / rate,
    /// or `initial_mean` and `initial_variance` before the first. An error names the key of a
    /// phase that is out of order, outside the episode, or has a bad mean or variance.
    pub fn schedule(
        &self,
        horizon: usize,
        rate_hz: f64,
        chambers: usize,
    ) -> Result<(Vec<Vec<f64>>, Vec<f64>), String> {
        let mut phases = vec![(
            0.0,
            self.initial_mean
                .vector(chambers, "controller.initial_mean")?,
            self.initial_variance,
        )];
        let duration = horizon as f64 / rate_hz;
        for (i, phase) in self.phases.iter().enumerate() {
            let key = format!("controller.phases[{i}]");
            let previous = phases[phases.len() - 1].0;
            if !(phase.from_s > previous && phase.from_s < duration) {
                return Err(format!(
                    "key `{key}.from_s`: expected a time after {previous} s and before the \
                     episode's end at {duration} s, got {}",
                    phase.from_s
                ));
            }
            if !(phase.variance.is_finite() && phase.variance > 0.0) {
                return Err(format!(
                    "key `{key}.variance`: must be positive and finite, got {}",
                    phase.variance
                ));
            }
            let mean = phase.mean.vector(chambers, &format!("{key}.mean"))?;
            phases.push((phase.from_s, mean, phase.variance));
        }
        Ok((0..horizon)
            .map(|t| {
                let time = t as f64 / rate_hz;
                let (_, mean, variance) = phases
                    .iter()
                    .rev()
                    .find(|p| p.0 <= time)
                    .expect("the first phase starts at 0");
                (mean.clone(), *variance)
            })
            .unzip())
    }
}

/// The initial controllers' mean action, `initial_mean = 1.5` or `initial_mean = [1.5, ...]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum InitialMean {
    /// The same mean on every chamber.
    Every(f64),
    /// One mean per chamber.
    PerChamber(Vec<f64>),
}

impl InitialMean {
    /// The mean action vector for a hand of `chambers` chambers; an error names the key when a
    /// per-chamber list has the wrong length or a value is not finite.
    pub fn vector(&self, chambers: usize, key: &str) -> Result<Vec<f64>, String> {
        let mean = match self {
            InitialMean::Every(m) => vec![*m; chambers],
            InitialMean::PerChamber(m) if m.len() == chambers => m.clone(),
            InitialMean::PerChamber(m) => {
                return Err(format!(
                    "key `{key}`: expected one number or a list of {chambers} \
                     (one per chamber), got a list of {}",
                    m.len()
                ))
            }
        };
        if mean.iter().all(|m| m.is_finite()) {
            Ok(mean)
        } else {
            Err(format!("key `{key}`: must be finite"))
        }
    }
}

/// The per-step dynamics fit, always under each condition's Normal-inverse-Wishart prior from
/// a Gaussian mixture over (x, u, x') tuples (the paper's and the public GPS code's fit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsConfig {
    pub regularization: f64,
    pub max_clusters: usize,
    pub min_samples_per_cluster: usize,
    /// Bounded history of each condition's prior (the reference's `max_samples`): it keeps
    /// the condition's last `max_trajectories - 1` trajectories.
    pub max_trajectories: usize,
    pub strength: f64,
}

/// What the policy network sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Observation {
    /// The full state.
    State,
    /// The state with marker positions relative to the hand mount.
    HandRelative,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyConfig {
    /// What the network sees: "state" or "hand_relative".
    pub observation: Observation,
    /// Widths of the hidden layers of the MLP.
    pub hidden: Vec<usize>,
    pub learning_rate: f64,
    /// Passes over the samples per policy update.
    pub epochs: usize,
    pub batch_size: usize,
    pub weight_decay: f64,
    /// What runs the optimiser steps: "libtorch" (absent: configs written before the key load
    /// as they trained) or "native" (plain Rust on the CPU; docs/design.md 4.5).
    #[serde(default)]
    pub trainer: Trainer,
    /// Where the libtorch trainer runs: "cpu" or "cuda" ([`Device`]; any other name is refused
    /// when the config is read; building the network is an error when CUDA is asked for and
    /// absent); "cuda" needs the libtorch trainer.
    pub device: Device,
    // Kept last: TOML writes this table after the plain keys.
    /// `[policy.early_stopping]`: stop each update once a held-out share of its rows stops
    /// improving; absent (the default), every update runs all `epochs`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub early_stopping: Option<EarlyStoppingConfig>,
}

/// `[policy.early_stopping]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EarlyStoppingConfig {
    /// The share of each update's rows held out, in (0, 1).
    pub validation_fraction: f64,
    /// Epochs without a better held-out loss before the update stops, at least 1.
    pub patience: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BadmmConfig {
    /// ν_t at the first iteration.
    pub initial_policy_weight: f64,
    /// Step of the Lagrange multipliers' dual ascent.
    pub lagrange_step: f64,
    /// Step s of the policy-weight update ν_t ← max(ν_t + s·KL_t, 0).
    pub policy_weight_step: f64,
}

impl TrainConfig {
    /// The numbers the GPS loop runs with.
    pub fn gps_settings(&self) -> gps::GpsSettings {
        gps::GpsSettings {
            seed: self.seed,
            algorithm: self.algorithm.gps_algorithm(),
            selection: match &self.demos.selection {
                Selection::MixtureKl => gps::DemoSelection::MixtureKl,
                Selection::Oracle { assignment } => gps::DemoSelection::Oracle {
                    demo_of_controller: assignment.clone(),
                },
                Selection::Single { .. } => gps::DemoSelection::Single,
            },
            samples: gps::SampleSettings {
                per_condition: self.samples.per_condition,
                policy_rollouts: self.samples.policy_rollouts,
                noise_smoothing: self.controller.noise_smoothing(),
            },
            trajectory: self.trajectory.clone(),
            dynamics_regularization: self.dynamics.regularization,
            badmm: gps::BadmmSettings {
                lagrange_step: self.badmm.lagrange_step,
                policy_weight_step: self.badmm.policy_weight_step,
            },
            policy: gps::PolicyFitSettings {
                epochs: self.policy.epochs,
                batch_size: self.policy.batch_size,
                learning_rate: self.policy.learning_rate,
                weight_decay: self.policy.weight_decay,
                early_stopping: self
                    .policy
                    .early_stopping
                    .as_ref()
                    .map(|e| gps::EarlyStopping {
                        validation_fraction: e.validation_fraction,
                        patience: e.patience,
                    }),
            },
        }
    }
}

/// The preset of a task shipped with the binary, as TOML text.
pub fn preset_text(task: Task) -> &'static str {
    match task {
        Task::Valve => include_str!("../presets/valve.toml"),
        Task::Abacus => include_str!("../presets/abacus.toml"),
        Task::Bottle => include_str!("../presets/bottle.toml"),
    }
}

/// Overlays `overlay` onto `base` key by key (tables merge recursively, other values replace).
pub fn merge(base: &mut toml::Table, overlay: toml::Table) {
    for (key, value) in overlay {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(key, v);
            }
        }
    }
}

/// Parses TOML `text` as a table; an error names `file`.
pub fn parse_table(text: &str, file: &str) -> Result<toml::Table, RunError> {
    text.parse::<toml::Table>()
        .map_err(|e| RunError::ConfigSyntax {
            file: file.into(),
            source: e.into(),
        })
}

/// A deserialisation error prefixed with the key it arose at, unless a table's own check
/// ([`crate::demo_selection`]) already names the key inside the table.
fn key_error(path: &str, message: &str) -> String {
    if message.starts_with("key `") {
        message.to_string()
    } else {
        format!("key `{path}`: {message}")
    }
}

impl TrainConfig {
    /// The effective configuration: the task's preset, overridden by `user_file` if given.
    pub fn load(task: Task, user_file: Option<&Path>) -> Result<TrainConfig, RunError> {
        let mut table = parse_table(preset_text(task), &format!("preset {task}"))?;
        let mut source = format!("preset {task}");
        if let Some(path) = user_file {
            source = path.display().to_string();
            let text = std::fs::read_to_string(path)
                .map_err(|e| RunError::file_because(path, "cannot read", e))?;
            let overlay = parse_table(&text, &source)?;
            if let Some(t) = overlay.get("task") {
                if t.as_str() != Some(task.name()) {
                    return Err(RunError::Config {
                        file: source,
                        message: format!("key `task` is {t}, but --task is `{task}`"),
                    });
                }
            }
            merge(&mut table, overlay);
        }
        crate::conditions::insert_default(&mut table);
        let config: TrainConfig = serde_path_to_error::deserialize(toml::Value::Table(table))
            .map_err(|e| RunError::Config {
                file: source.clone(),
                message: key_error(&e.path().to_string(), &e.inner().to_string()),
            })?;
        config.validate().map_err(|message| RunError::Config {
            file: source,
            message,
        })?;
        Ok(config)
    }

    /// The configuration as TOML text (what `--print-config` shows and the run folder keeps).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a TrainConfig always serialises to TOML")
    }

    /// Range checks; the message names the offending key. The sections are checked in the
    /// file's order, and the first error is the one reported.
    pub fn validate(&self) -> Result<(), String> {
        self.validate_run_and_demos()?;
        self.validate_controller()?;
        self.validate_trajectory()?;
        self.validate_dynamics()?;
        self.validate_policy()?;
        self.validate_badmm()
    }

    /// `iterations`, `samples`, `conditions` (training placements of the task) and `demos`
    /// (an oracle assignment needs one demonstration per placement).
    fn validate_run_and_demos(&self) -> Result<(), String> {
        at_least("iterations", self.iterations, 1)?;
        at_least("samples.per_condition", self.samples.per_condition, 2)?;
        crate::conditions::validate(self.task, &self.conditions, self.local_bound)?;
        if let Selection::Oracle { assignment } = &self.demos.selection {
            if assignment.len() != self.conditions.len() {
                return Err(format!(
                    "key `demos.oracle_assignment`: {} entries, but key `conditions` lists {} \
                     training placements ({}); expected one demonstration index per placement",
                    assignment.len(),
                    self.conditions.len(),
                    self.conditions.join(", ")
                ));
            }
        }
        positive("demos.tracking_scale", self.demos.tracking_scale)
    }

    /// `controller`: its variance and noise, and a schedule that covers the task's horizon.
    fn validate_controller(&self) -> Result<(), String> {
        positive(
            "controller.initial_variance",
            self.controller.initial_variance,
        )?;
        non_negative(
            "controller.smooth_noise_sigma",
            self.controller.smooth_noise_sigma,
        )?;
        self.controller.schedule(
            hand_sim::scene::horizon(self.task),
            hand_sim::HandParams::default().control_rate_hz,
            hand_sim::CHAMBERS,
        )?;
        Ok(())
    }

    /// `trajectory`: the KL step and the step-multiplier range, the inner iterations and
    /// the cost weights.
    fn validate_trajectory(&self) -> Result<(), String> {
        positive("trajectory.base_kl_step", self.trajectory.base_kl_step)?;
        positive(
            "trajectory.min_step_multiplier",
            self.trajectory.min_step_multiplier,
        )?;
        if self.trajectory.max_step_multiplier < self.trajectory.min_step_multiplier {
            return Err(
                "key `trajectory.max_step_multiplier`: must be at least min_step_multiplier".into(),
            );
        }
        at_least(
            "trajectory.inner_iterations",
            self.trajectory.inner_iterations,
            1,
        )?;
        non_negative("trajectory.action_penalty", self.trajectory.action_penalty)?;
        non_negative(
            "trajectory.pressure_penalty",
            self.trajectory.pressure_penalty,
        )?;
        non_negative(
            "trajectory.max_entropy_weight",
            self.trajectory.max_entropy_weight,
        )
    }

    /// `dynamics`: the regulariser and the prior's mixture sizes and strength.
    fn validate_dynamics(&self) -> Result<(), String> {
        positive("dynamics.regularization", self.dynamics.regularization)?;
        at_least("dynamics.max_clusters", self.dynamics.max_clusters, 2)?;
        at_least(
            "dynamics.min_samples_per_cluster",
            self.dynamics.min_samples_per_cluster,
            1,
        )?;
        at_least(
            "dynamics.max_trajectories",
            self.dynamics.max_trajectories,
            2,
        )?;
        positive("dynamics.strength", self.dynamics.strength)
    }

    /// `policy`: the network, its training, and a device the trainer supports (CUDA only
    /// with libtorch; an unknown device name is already refused by deserialisation).
    fn validate_policy(&self) -> Result<(), String> {
        if self.policy.hidden.is_empty() || self.policy.hidden.contains(&0) {
            return Err("key `policy.hidden`: one or more positive layer widths".into());
        }
        positive("policy.learning_rate", self.policy.learning_rate)?;
        at_least("policy.epochs", self.policy.epochs, 1)?;
        at_least("policy.batch_size", self.policy.batch_size, 1)?;
        if let Some(stopping) = &self.policy.early_stopping {
            at_least("policy.early_stopping.patience", stopping.patience, 1)?;
            let f = stopping.validation_fraction;
            if !(f > 0.0 && f < 1.0) {
                return Err(format!(
                    "key `policy.early_stopping.validation_fraction`: expected a number between 0 and 1 (exclusive), got {f}"
                ));
            }
        }
        non_negative("policy.weight_decay", self.policy.weight_decay)?;
        if self.policy.device == Device::Cuda && self.policy.trainer != Trainer::Libtorch {
            return Err(
                "key `policy.device`: \"cuda\" needs `policy.trainer = \"libtorch\"`".into(),
            );
        }
        Ok(())
    }

    /// `badmm`: the initial policy weight and the dual steps.
    fn validate_badmm(&self) -> Result<(), String> {
        positive(
            "badmm.initial_policy_weight",
            self.badmm.initial_policy_weight,
        )?;
        non_negative("badmm.lagrange_step", self.badmm.lagrange_step)?;
        if self.badmm.policy_weight_step.is_nan() || self.badmm.policy_weight_step < 0.0 {
            return Err("key `badmm.policy_weight_step`: must be non-negative".into());
        }
        Ok(())
    }
}

/// `Ok` if `v` is positive and finite, else the error naming `key`.
fn positive(key: &str, v: f64) -> Result<(), String> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(format!("key `{key}`: must be positive and finite, got {v}"))
    }
}

/// `Ok` if `v` is non-negative and finite, else the error naming `key`.
fn non_negative(key: &str, v: f64) -> Result<(), String> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(format!(
            "key `{key}`: must be non-negative and finite, got {v}"
        ))
    }
}

/// `Ok` if `v` is at least `min`, else the error naming `key`.
fn at_least(key: &str, v: usize, min: usize) -> Result<(), String> {
    if v >= min {
        Ok(())
    } else {
        Err(format!("key `{key}`: must be at least {min}, got {v}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Text that is not TOML is refused naming the file, with TOML's error (line and column)
    /// in the message and as the source.
    #[test]
    fn a_config_that_is_not_toml_keeps_the_toml_error_as_its_source() {
        let error = parse_table("[policy\n", "user.toml").unwrap_err();
        let toml = crate::error::cause_of::<toml::de::Error>(&error)
            .expect("a TOML error in the source chain");
        assert_eq!(error.to_string(), format!("user.toml: {toml}"));
    }

    #[test]
    fn controller_phases_take_over_at_their_start_times() {
        let controller = ControllerConfig {
            initial_variance: 0.1,
            initial_mean: InitialMean::PerChamber(vec![1.5, -1.0]),
            phases: vec![
                ControllerPhase {
                    from_s: 0.4,
                    mean: InitialMean::Every(0.5),
                    variance: 0.01,
                },
                ControllerPhase {
                    from_s: 0.5,
                    mean: InitialMean::PerChamber(vec![0.0, 2.0]),
                    variance: 0.02,
                },
            ],
            smooth_noise_sigma: 0.0,
            smooth_noise_renormalize: true,
        };
        let (means, variances) = controller.schedule(5, 5.0, 2).unwrap();
        assert_eq!(means[0], [1.5, -1.0]);
        assert_eq!(means[1], [1.5, -1.0]);
        assert_eq!(means[2], [0.5, 0.5]);
        assert_eq!(means[3], [0.0, 2.0]);
        assert_eq!(means[4], [0.0, 2.0]);
        assert_eq!(variances, [0.1, 0.1, 0.01, 0.02, 0.02]);
        let constant = ControllerConfig {
            phases: vec![],
            ..controller.clone()
        };
        let (means, variances) = constant.schedule(3, 5.0, 2).unwrap();
        assert_eq!(means, vec![vec![1.5, -1.0]; 3]);
        assert_eq!(variances, [0.1; 3]);
    }

    #[test]
    fn noise_smoothing_is_off_at_zero_sigma() {
        let bottle = TrainConfig::load(Task::Bottle, None).unwrap();
        let mut controller = bottle.controller;
        controller.smooth_noise_sigma = 0.0;
        assert_eq!(controller.noise_smoothing(), None);
        controller.smooth_noise_sigma = 1.5;
        controller.smooth_noise_renormalize = false;
        let smoothing = controller.noise_smoothing().unwrap();
        assert_eq!((smoothing.sigma_steps, smoothing.renormalize), (1.5, false));
    }

    #[test]
    fn early_stopping_is_off_in_the_presets_and_its_values_are_checked() {
        let mut valve = TrainConfig::load(Task::Valve, None).unwrap();
        assert_eq!(valve.gps_settings().policy.early_stopping, None);
        for (fraction, patience, key) in [
            (0.0, 5, "validation_fraction"),
            (1.0, 5, "validation_fraction"),
            (f64::NAN, 5, "validation_fraction"),
            (0.1, 0, "patience"),
        ] {
            valve.policy.early_stopping = Some(EarlyStoppingConfig {
                validation_fraction: fraction,
                patience,
            });
            let message = valve.validate().unwrap_err();
            assert!(
                message.contains(&format!("policy.early_stopping.{key}")),
                "{message}"
            );
        }
        valve.policy.early_stopping = Some(EarlyStoppingConfig {
            validation_fraction: 0.1,
            patience: 10,
        });
        assert!(valve.validate().is_ok());
        let stopping = valve.gps_settings().policy.early_stopping.unwrap();
        assert_eq!((stopping.validation_fraction, stopping.patience), (0.1, 10));
    }

    /// A config written before `policy.trainer` existed trains as it did, with libtorch; the
    /// presets use the native trainer, and CUDA is refused without libtorch.
    #[test]
    fn trainer_is_libtorch_when_absent_and_cuda_needs_libtorch() {
        let mut valve = TrainConfig::load(Task::Valve, None).unwrap();
        assert_eq!(valve.policy.trainer, Trainer::Native);
        let mut table = parse_table(&valve.to_toml(), "saved").unwrap();
        let policy = table
            .get_mut("policy")
            .and_then(|p| p.as_table_mut())
            .unwrap();
        assert!(policy.remove("trainer").is_some());
        let saved: TrainConfig = toml::Value::Table(table).try_into().unwrap();
        assert_eq!(saved.policy.trainer, Trainer::Libtorch);
        valve.policy.device = Device::Cuda;
        let message = valve.validate().unwrap_err();
        assert!(message.contains("policy.trainer"), "{message}");
    }

    /// `policy.device` reads and writes the config files' text ("cpu" in every preset), and
    /// a name that is not a device is refused when the config is read, with the key and the
    /// valid names.
    #[test]
    fn device_keeps_its_text_and_an_unknown_one_is_refused_naming_the_key() {
        for task in Task::ALL {
            let config = TrainConfig::load(task, None).unwrap();
            assert_eq!(config.policy.device, Device::Cpu);
            let text = config.to_toml();
            assert!(text.contains("\ndevice = \"cpu\"\n"), "{text}");
            let table = parse_table(&text, "saved").unwrap();
            let saved: TrainConfig = toml::Value::Table(table).try_into().unwrap();
            assert_eq!(saved, config);
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("gpu.toml");
        std::fs::write(&path, "[policy]\ndevice = \"gpu\"\n").unwrap();
        let message = match TrainConfig::load(Task::Valve, Some(&path)) {
            Err(RunError::Config { message, .. }) => message,
            other => panic!("expected a config error, got {other:?}"),
        };
        // The text the check after deserialisation gave before `Device` (toml then adds the
        // key's path on a line of its own, as to every deserialisation error).
        assert!(
            message.starts_with("key `policy.device`: expected \"cpu\" or \"cuda\", got \"gpu\""),
            "{message}"
        );
    }
}
