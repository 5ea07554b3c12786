//! BADMM's dual step (docs/design.md 4.5): the Lagrange multipliers λ_t move along the
//! difference between the controller's and the policy's actions on the samples, and at the
//! last inner iteration the policy weights ν_t follow the policy-controller KL.

use lfd_core::badmm::{sample_policy_kl, DualRates, PolicyWeightRule};
use lfd_core::LinearGaussianController;

use crate::condition::ConditionState;
use crate::dynamics::ConditionModel;
use crate::error::{numerics, GpsError};
use crate::policy_step::PolicyAround;
use crate::settings::BadmmSettings;

/// The dual step of every condition. With `last` (the last inner iteration) it also updates
/// ν_t from the per-step KL between `controllers[c]` and the policy (its mean at the samples,
/// covariance `policy_covariance`) and returns each condition's mean KL per step; otherwise
/// it returns None.
pub fn dual_update<E, L>(
    conditions: &mut [ConditionState],
    controllers: &[LinearGaussianController],
    policy: &[PolicyAround],
    models: &[ConditionModel],
    policy_covariance: &[f64],
    settings: &BadmmSettings,
    last: bool,
) -> Result<Option<Vec<f64>>, GpsError<E, L>>
where
    E: std::error::Error + 'static,
    L: std::error::Error + 'static,
{
    let rates = DualRates {
        mean_rate: settings.lagrange_step,
        gain_rate: 0.0,
    };
    let weight_rule = PolicyWeightRule::DualGradient {
        step: settings.policy_weight_step,
    };
    let mut mean_kl = Vec::with_capacity(conditions.len());
    for (c, cond) in conditions.iter_mut().enumerate() {
        let (n, states) = (models[c].batch.count(), models[c].batch.states());
        let means = &policy[c].means;
        cond.duals
            .dual_step(
                &controllers[c],
                &policy[c].linearisation,
                n,
                states,
                means,
                rates,
            )
            .map_err(numerics("BADMM dual step"))?;
        if last {
            let kl = sample_policy_kl(&controllers[c], n, states, means, policy_covariance)
                .map_err(numerics("policy KL"))?;
            cond.duals
                .update_policy_weights(weight_rule, &kl, cond.previous_policy_kl.as_deref())
                .map_err(numerics("policy weights"))?;
            mean_kl.push(kl.iter().sum::<f64>() / kl.len() as f64);
            cond.previous_policy_kl = Some(kl);
        }
    }
    Ok(last.then_some(mean_kl))
}
