//! The step-size update (docs/design.md 4.5, 4.8): the KL bound ε of each condition's next
//! controller update grows or shrinks with how well the last update's predicted improvement
//! matched the actual one: of the BADMM objective per condition ([`update_step_sizes`]), or
//! under MDGPS of the expected cost, averaged over the conditions
//! ([`update_step_sizes_mdgps`]).

use lfd_core::badmm::{
    laplace_cost, laplace_objective, laplace_policy_kl, ObjectiveEstimates, StepSizeRule,
};
use lfd_core::lqg::forward_pass;
use lfd_core::mdgps::{laplace_total_cost, next_step_mult, step_ratio, CostEstimates, StepRule};
use lfd_core::{LfdError, LinearDynamics, LinearGaussianController, QuadraticCost};

use crate::condition::ConditionState;
use crate::demo_selection::ConditionCost;
use crate::dynamics::ConditionModel;
use crate::error::{numerics, GpsError};
use crate::policy_step::PolicyAround;
use crate::settings::TrajectorySettings;

/// The model an objective is estimated under: dynamics, x_0's Gaussian, cost, the policy's
/// linearisation and the policy weights ν_t.
struct Estimate<'a> {
    dynamics: &'a LinearDynamics,
    x0: (&'a [f64], &'a [f64]),
    cost: &'a QuadraticCost,
    policy_linearisation: &'a LinearGaussianController,
    policy_weight: &'a [f64],
}

impl Estimate<'_> {
    /// J = Σ_t E[ℓ_t] + Σ_t ν_t KL_t under the controller's Laplace (forward-pass) marginals.
    fn objective(&self, controller: &LinearGaussianController) -> Result<f64, LfdError> {
        let marginals = forward_pass(controller, self.dynamics, self.x0.0, self.x0.1)?;
        let cost_t = laplace_cost(&marginals, self.cost)?;
        let kl_t = laplace_policy_kl(&marginals, controller, self.policy_linearisation)?;
        laplace_objective(&cost_t, &kl_t, self.policy_weight)
    }
}

/// Updates every condition's step multiplier from the previous iteration's estimates
/// (conditions in their first iteration keep theirs): the previous controller under the
/// previous model, the current controller under the previous model (predicted), and the
/// current controller under this iteration's model (actual).
pub fn update_step_sizes<E, L>(
    conditions: &mut [ConditionState],
    models: &[ConditionModel],
    costs: &[ConditionCost],
    policy: &[PolicyAround],
    settings: &TrajectorySettings,
) -> Result<(), GpsError<E, L>>
where
    E: std::error::Error + 'static,
    L: std::error::Error + 'static,
{
    let rule = StepSizeRule {
        base_kl_step: settings.base_kl_step,
        min_step_mult: settings.min_step_multiplier,
        max_step_mult: settings.max_step_multiplier,
    };
    for (c, cond) in conditions.iter_mut().enumerate() {
        let Some(prev) = &cond.previous else {
            continue;
        };
        let before = Estimate {
            dynamics: &prev.dynamics,
            x0: (&prev.initial_mean, &prev.initial_covariance),
            cost: &prev.cost,
            policy_linearisation: &prev.policy_linearisation,
            policy_weight: &prev.policy_weight,
        };
        let now = Estimate {
            dynamics: &models[c].dynamics,
            x0: (&models[c].initial_mean, &models[c].initial_covariance),
            cost: &costs[c].cost,
            policy_linearisation: &policy[c].linearisation,
            policy_weight: &cond.duals.policy_weight,
        };
        let previous = before.objective(&prev.controller);
        let predicted_new = before.objective(&cond.controller);
        let actual_new = now.objective(&cond.controller);
        let estimates = ObjectiveEstimates {
            previous: previous.map_err(numerics("step size"))?,
            predicted_new: predicted_new.map_err(numerics("step size"))?,
            actual_new: actual_new.map_err(numerics("step size"))?,
        };
        let horizon = cond.controller.horizon();
        cond.step_multiplier = rule
            .next_step_mult(cond.step_multiplier, prev.update_kl, horizon, estimates)
            .map_err(numerics("step size"))?;
    }
    Ok(())
}

/// MDGPS's step-size update (the reference's `AlgorithmMDGPS._stepadjust`; lfd-core
/// [`lfd_core::mdgps`]): per condition the Laplace cost of the previous policy linearisation
/// and of the previous C-step's controller (the current controller) under the previous
/// model, and of the current linearisation `policy[c]` under this iteration's; with the
/// samples' mean costs, averaged over the conditions into one ratio r that scales every
/// condition's multiplier. Nothing changes before every condition has a previous iteration.
pub fn update_step_sizes_mdgps<E, L>(
    conditions: &mut [ConditionState],
    models: &[ConditionModel],
    costs: &[ConditionCost],
    policy: &[PolicyAround],
    settings: &TrajectorySettings,
    rule: StepRule,
) -> Result<(), GpsError<E, L>>
where
    E: std::error::Error + 'static,
    L: std::error::Error + 'static,
{
    let mut estimates = Vec::with_capacity(conditions.len());
    for (c, cond) in conditions.iter().enumerate() {
        let Some(prev) = &cond.previous else {
            return Ok(());
        };
        let (x0, s0) = (&prev.initial_mean, &prev.initial_covariance);
        let before = |p: &LinearGaussianController| {
            laplace_total_cost(p, &prev.dynamics, x0, s0, &prev.cost)
        };
        let (model, cost) = (&models[c], &costs[c].cost);
        let (x0, s0) = (&model.initial_mean, &model.initial_covariance);
        let now = laplace_total_cost(&policy[c].linearisation, &model.dynamics, x0, s0, cost);
        let context = || format!("step size of condition {}", cond.name);
        estimates.push(CostEstimates {
            previous_laplace: before(&prev.policy_linearisation).map_err(numerics(context()))?,
            previous_mc: prev.mean_cost,
            predicted: before(&cond.controller).map_err(numerics(context()))?,
            current_laplace: now.map_err(numerics(context()))?,
            current_mc: costs[c].mean_cost,
        });
    }
    let ratio = step_ratio(&estimates, rule).map_err(numerics("step size"))?;
    for cond in conditions {
        cond.step_multiplier = next_step_mult(
            ratio,
            cond.step_multiplier,
            settings.min_step_multiplier,
            settings.max_step_multiplier,
        );
    }
    Ok(())
}
