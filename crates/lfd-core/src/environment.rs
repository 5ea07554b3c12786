//! The interface between the learning algorithm and a hand, simulated or real.

use serde::{Deserialize, Serialize};

use crate::layout::StateLayout;
use crate::sample::Sample;

/// What a condition (placement) is for: training a local controller, choosing settings
/// (validation), the final report (test), or one point of a generalization curve (offset).
///
/// Settings are chosen on `Train`, `ExtraTrain` and `Validation` placements only; `Test`
/// placements are evaluated once, for the report. `ExtraTrain` placements are training
/// placements beyond the paper's: a method that trains more controllers (`ours_dense`) trains
/// at them, and every other method meets them held out, like validation placements. `Offset`
/// placements are made on demand along a task's placement axis (`gps-cli eval --offsets`) and
/// belong to no fixed split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    Train,
    ExtraTrain,
    Validation,
    Test,
    Offset,
}

impl Split {
    /// The fixed splits a scene's own placements belong to, in report order.
    pub const FIXED: [Split; 4] = [
        Split::Train,
        Split::ExtraTrain,
        Split::Validation,
        Split::Test,
    ];

    /// The split's name as written in reports and accepted on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::ExtraTrain => "extra_train",
            Split::Validation => "validation",
            Split::Test => "test",
            Split::Offset => "offset",
        }
    }
}

impl Split {
    /// Whether a local controller may be trained at placements of this split.
    pub fn is_training(self) -> bool {
        matches!(self, Split::Train | Split::ExtraTrain)
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A named condition of a task: one placement of the hand relative to the object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionInfo {
    pub name: String,
    pub split: Split,
}

/// Anything that maps a state to an action: linear-Gaussian controllers, the network,
/// open-loop sequences.
pub trait Policy: Sync {
    /// Writes u_t for state x_t into `action`. `noise` holds dU standard-normal numbers drawn
    /// by the environment from the rollout's seed; a stochastic policy uses them for its
    /// exploration noise, a deterministic one ignores them.
    fn act(&self, t: usize, state: &[f64], noise: &[f64], action: &mut [f64]);
}

impl Policy for crate::controller::LinearGaussianController {
    fn act(&self, t: usize, state: &[f64], noise: &[f64], action: &mut [f64]) {
        crate::controller::LinearGaussianController::act(self, t, state, noise, action)
    }
}

/// A task on a hand: its state layout, horizon, control rate, conditions and rollouts.
///
/// `rollout` is a pure function of (condition, policy, seed), and the environment is
/// `Send + Sync`, so rollouts can run in parallel with the same results as serial ones.
pub trait Environment: Send + Sync {
    type Error: std::error::Error + Send + Sync + 'static;
    /// What an episode reports besides its sample: for a simulator, the task's success
    /// measures of the true final state, which the learner never sees, and on request a
    /// recording for the logs.
    type Report: Send;

    /// The layout of the state vector.
    fn layout(&self) -> &StateLayout;
    /// T, steps per episode.
    fn horizon(&self) -> usize;
    /// Control steps per second.
    fn control_rate_hz(&self) -> f64;
    /// The task's conditions (placements), training and test.
    fn conditions(&self) -> &[ConditionInfo];
    /// Runs one episode of `policy` from condition `condition` with randomness from `seed`.
    fn rollout(
        &self,
        condition: usize,
        policy: &dyn Policy,
        seed: u64,
    ) -> Result<Sample, Self::Error>;
    /// Like [`Environment::rollout`] (the same sample for the same arguments), with the
    /// episode's report; `record` asks for a recording of the whole episode.
    fn rollout_reported(
        &self,
        condition: usize,
        policy: &dyn Policy,
        seed: u64,
        record: bool,
    ) -> Result<(Sample, Self::Report), Self::Error>;
}
