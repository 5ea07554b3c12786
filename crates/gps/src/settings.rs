//! The numbers Algorithm 1 runs with, as typed values: the binary builds them from its
//! configuration file; the loop reads nothing else.

use lfd_core::exploration_noise::NoiseSmoothing;
pub use lfd_core::mdgps::StepRule;
use serde::{Deserialize, Serialize};

/// How local controllers are matched to demonstrations (docs/design.md 4.1).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DemoSelection {
    /// The paper's method: soft correspondence weights from the variational bound on the
    /// mixture KL divergence.
    MixtureKl,
    /// A fixed assignment: controller c follows demonstration `demo_of_controller[c]`.
    Oracle { demo_of_controller: Vec<usize> },
    /// Every controller follows the one demonstration the targets hold.
    Single,
}

/// Sampling (Algorithm 1, step 1).
#[derive(Debug, Clone, PartialEq)]
pub struct SampleSettings {
    /// N, rollouts of each controller per iteration.
    pub per_condition: usize,
    /// Noise-free rollouts of the policy per condition and iteration from the second on; their
    /// states join the policy's regression data, labelled with the controller's action.
    pub policy_rollouts: usize,
    /// Temporally smoothed exploration noise of the controllers' samples; None draws the
    /// environment's per-step noise.
    pub noise_smoothing: Option<NoiseSmoothing>,
}

/// The KL-constrained trajectory optimisation and its step size (docs/design.md 4.4, 4.5):
/// also the `[trajectory]` table of a training config, as it is read and written (the
/// fields in the order the TOML lists them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrajectorySettings {
    /// ε per time step of the KL constraint, before the step multiplier.
    pub base_kl_step: f64,
    pub min_step_multiplier: f64,
    pub max_step_multiplier: f64,
    /// n, BADMM inner iterations per outer iteration.
    pub inner_iterations: usize,
    /// R = action_penalty · I in the LfD cost.
    pub action_penalty: f64,
    /// Entropy bonus weight of the maximum-entropy LQG (0 = none).
    pub max_entropy_weight: f64,
    /// w of ½ w Σ_c p_c², a cost on the chamber pressures beyond the paper's LfD cost (0 =
    /// the paper's). The LfD cost sees only the object, so a chamber whose finger touches
    /// nothing costs nothing to inflate, and the controllers' zero-mean exploration noise
    /// inflates such chambers on average; the policy that copies them then inflates them too,
    /// and at a placement it was not trained at such a finger can block the lever. At 0 the
    /// key is not written, and a config without it reads as 0: the paper's configs read and
    /// write as they did before the term existed.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub pressure_penalty: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// BADMM's dual updates (docs/design.md 4.5).
#[derive(Debug, Clone, PartialEq)]
pub struct BadmmSettings {
    /// Step of the Lagrange multipliers' dual ascent.
    pub lagrange_step: f64,
    /// Step s of the policy-weight update ν_t ← max(ν_t + s·KL_t, 0).
    pub policy_weight_step: f64,
}

/// The optimiser of the policy step; its shuffle seed is derived per update.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyFitSettings {
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    pub weight_decay: f64,
    pub early_stopping: Option<crate::learner::EarlyStopping>,
}

/// Which guided policy search an outer iteration runs after its samples, dynamics and costs
/// (docs/design.md 4.5, 4.8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Algorithm {
    /// The paper's BADMM: inner iterations of policy update, duals and a trajectory update
    /// anchored at the sampling controller.
    #[default]
    Badmm,
    /// Mirror-descent GPS (cbfinn/gps `AlgorithmMDGPS`): a C-step whose KL bound is to the
    /// policy's linearisation, then one supervised S-step.
    Mdgps(MdgpsSettings),
}

impl Algorithm {
    /// Whether the samples of iteration `iteration` come from the policy (MDGPS with
    /// `sample_on_policy`, from the second iteration on: before it the policy is untrained).
    pub fn samples_on_policy(&self, iteration: usize) -> bool {
        matches!(self, Algorithm::Mdgps(m) if m.sample_on_policy) && iteration > 0
    }
}

/// MDGPS's own settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MdgpsSettings {
    /// Sample the policy π_θ (mean plus its own noise, √Σ_π z) instead of the local
    /// controllers (the reference's `sample_on_policy`).
    pub sample_on_policy: bool,
    /// Which cost estimates the step-size rule compares (the reference's `step_rule`).
    pub step_rule: StepRule,
}

/// Everything the outer iteration depends on besides the environment, the demonstrations and
/// the training state.
#[derive(Debug, Clone, PartialEq)]
pub struct GpsSettings {
    /// The run's seed: every draw is derived from it ([`crate::seeds`]).
    pub seed: u64,
    pub algorithm: Algorithm,
    pub selection: DemoSelection,
    pub samples: SampleSettings,
    pub trajectory: TrajectorySettings,
    /// Ridge regulariser of the dynamics fit.
    pub dynamics_regularization: f64,
    pub badmm: BadmmSettings,
    pub policy: PolicyFitSettings,
}
