//! One training condition (a placement with its own local controller) and what it carries
//! from one outer iteration to the next.

use lfd_core::badmm::BadmmDuals;
use lfd_core::dynamics_fit::{DynamicsPriorGmm, GmmPriorConfig};
use lfd_core::policy_linearisation::PolicyPriorGmm;
use lfd_core::{LfdError, LinearDynamics, LinearGaussianController, QuadraticCost};
use serde::{Deserialize, Serialize};

/// What the step-size rule needs of the previous iteration for one condition: the
/// controller that drew its samples and the dynamics, initial state, cost, policy
/// linearisation and policy weights estimated from them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PreviousIteration {
    pub controller: LinearGaussianController,
    pub dynamics: LinearDynamics,
    pub initial_mean: Vec<f64>,
    pub initial_covariance: Vec<f64>,
    pub cost: QuadraticCost,
    pub policy_linearisation: LinearGaussianController,
    pub policy_weight: Vec<f64>,
    /// KL of the controller update made at that iteration.
    pub update_kl: f64,
    /// The mean total LfD cost of that iteration's samples (MDGPS's Monte-Carlo step rule);
    /// 0 in checkpoints written before it was kept.
    #[serde(default)]
    pub mean_cost: f64,
}

/// The per-condition part of the training state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionState {
    /// The condition's index in the environment.
    pub condition: usize,
    pub name: String,
    /// The local controller that samples this iteration.
    pub controller: LinearGaussianController,
    /// η, the KL multiplier the next η search starts from.
    pub kl_multiplier: f64,
    /// The step-size multiplier of the KL bound.
    pub step_multiplier: f64,
    /// BADMM's Lagrange multipliers and policy weights ν_t.
    pub duals: BadmmDuals,
    /// The GMM prior of this condition's dynamics fit, over its own samples (as in the
    /// reference, where each condition has its own).
    pub dynamics_prior: DynamicsPriorGmm,
    /// The GMM prior of the policy linearisation.
    pub policy_prior: PolicyPriorGmm,
    /// The previous iteration's policy-controller KL per step, for the ν rule.
    pub previous_policy_kl: Option<Vec<f64>>,
    pub previous: Option<PreviousIteration>,
}

impl ConditionState {
    /// A condition before its first iteration: `controller` samples first, η and the step
    /// multiplier start at 1, ν_t at `initial_policy_weight`, and both priors are empty.
    pub fn new(
        condition: usize,
        name: impl Into<String>,
        controller: LinearGaussianController,
        initial_policy_weight: f64,
        prior: &GmmPriorConfig,
    ) -> Result<ConditionState, LfdError> {
        let (horizon, dx, du) = (
            controller.horizon(),
            controller.state_dim(),
            controller.action_dim(),
        );
        Ok(ConditionState {
            condition,
            name: name.into(),
            controller,
            kl_multiplier: 1.0,
            step_multiplier: 1.0,
            duals: BadmmDuals::new(horizon, dx, du, initial_policy_weight)?,
            dynamics_prior: DynamicsPriorGmm::new(prior.clone())?,
            policy_prior: PolicyPriorGmm::new(prior.clone())?,
            previous_policy_kl: None,
            previous: None,
        })
    }
}
