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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::*;

    /// Two samples of two steps: x = (1, 2) and (3, -2).
    fn states() -> Vec<Vec<f64>> {
        vec![vec![1.0, 2.0], vec![3.0, -2.0]]
    }

    /// K = (0.5, -1), k = (0.1, 0.2), Σ = (0.25, 0.5), so P = (4, 2).
    fn controller() -> LinearGaussianController {
        scalar_controller(&[0.5, -1.0], &[0.1, 0.2], &[0.25, 0.5])
    }

    /// The controller's mean action K_t x + k_t at sample i, step t.
    fn controller_action(i: usize, t: usize) -> f64 {
        let c = controller();
        c.gain(t)[0] * states()[i][t] + c.bias(t)[0]
    }

    fn setup(
        policy_means: Vec<f64>,
    ) -> (Vec<ConditionState>, Vec<PolicyAround>, Vec<ConditionModel>) {
        let conditions = vec![condition(0, controller(), 0.5)];
        let policy = vec![PolicyAround {
            // Gains 2 ≠ the controller's: λ_K would move if its rate were not 0.
            linearisation: scalar_controller(&[2.0, 2.0], &[0.0, 0.0], &[0.5, 0.5]),
            means: policy_means,
        }];
        let dynamics = Scalar {
            a: 1.0,
            b: 1.0,
            f: 0.0,
            noise: 1.0,
        }
        .dynamics(2);
        let models = vec![model(dynamics, (0.0, 1.0), &states())];
        (conditions, policy, models)
    }

    const SETTINGS: BadmmSettings = BadmmSettings {
        lagrange_step: 0.1,
        policy_weight_step: 5.0,
    };
    /// Σ^π = 0.5 at both steps.
    const POLICY_COVARIANCE: [f64; 2] = [0.5, 0.5];

    /// The multipliers ascend along the controller-policy gap on the samples,
    /// λ_k,t ← λ_k,t − α ν_t P_t mean_i(K_t x_i,t + k_t − π_i,t) (α = `lagrange_step`, λ_K's
    /// rate 0), with the ν_t from before this step; and at the last inner iteration
    /// ν_t ← max(ν_t + s kl_t, 0), kl_t = ½(Σ_t/Σ^π − 1 + ln(Σ^π/Σ_t)) + ½ mean_i (π_i,t −
    /// u_i,t)²/Σ^π, the sample KL(controller ‖ policy); the mean of kl_t is returned and kl_t
    /// kept for the next ν rule.
    #[test]
    fn the_multipliers_follow_the_action_gap_and_the_weights_the_policy_kl() {
        // π at (sample, step): the controller's actions are (0.6, -1.8) and (1.6, 2.2).
        let means = vec![0.4, -1.5, 1.9, 2.5];
        let gap = |t: usize| {
            (0..2)
                .map(|i| controller_action(i, t) - means[i * 2 + t])
                .sum::<f64>()
                / 2.0
        };
        let (precision, var, nu): ([f64; 2], [f64; 2], f64) = ([4.0, 2.0], [0.25, 0.5], 0.5);
        let lambda: Vec<f64> = (0..2).map(|t| -0.1 * nu * precision[t] * gap(t)).collect();
        let kl: Vec<f64> = (0..2)
            .map(|t| {
                let mahalanobis = (0..2)
                    .map(|i| (means[i * 2 + t] - controller_action(i, t)).powi(2))
                    .sum::<f64>()
                    / 2.0
                    / 0.5;
                0.5 * (var[t] / 0.5 - 1.0 + (0.5 / var[t]).ln()) + 0.5 * mahalanobis
            })
            .collect();

        // Not the last inner iteration: λ only.
        let (mut conditions, policy, models) = setup(means.clone());
        let out = dual_update::<NoError, NoError>(
            &mut conditions,
            &[controller()],
            &policy,
            &models,
            &POLICY_COVARIANCE,
            &SETTINGS,
            false,
        )
        .unwrap();
        assert_eq!(out, None);
        let duals = &conditions[0].duals;
        assert_all_close(&duals.lambda_bias, &lambda, "λ_k");
        assert_eq!(duals.lambda_gain, vec![0.0; 2]);
        assert_eq!(duals.policy_weight, vec![nu; 2]);
        assert_eq!(conditions[0].previous_policy_kl, None);

        // The last: λ with the old ν, then ν.
        let (mut conditions, policy, models) = setup(means.clone());
        let out = dual_update::<NoError, NoError>(
            &mut conditions,
            &[controller()],
            &policy,
            &models,
            &POLICY_COVARIANCE,
            &SETTINGS,
            true,
        )
        .unwrap()
        .unwrap();
        let duals = &conditions[0].duals;
        for t in 0..2 {
            assert_close(
                duals.lambda_bias[t],
                lambda[t],
                1e-12,
                "λ_k at the last iteration",
            );
            assert_close(duals.policy_weight[t], nu + 5.0 * kl[t], 1e-12, "ν_t");
        }
        assert_close(out[0], (kl[0] + kl[1]) / 2.0, 1e-12, "mean KL per step");
        let kept = conditions[0].previous_policy_kl.as_ref().unwrap();
        for t in 0..2 {
            assert_close(kept[t], kl[t], 1e-12, "kept kl_t");
        }
    }

    /// Where the policy's mean equals the controller's at every sample, the gap is zero and the
    /// multipliers stay where they are (the fixed point of the dual ascent); the KL left is
    /// the covariance part alone, ½(Σ_t/Σ^π − 1 + ln(Σ^π/Σ_t)).
    #[test]
    fn a_policy_that_agrees_with_the_controller_leaves_the_multipliers() {
        let means: Vec<f64> = (0..2)
            .flat_map(|i| (0..2).map(move |t| controller_action(i, t)))
            .collect();
        let (mut conditions, policy, models) = setup(means);
        let out = dual_update::<NoError, NoError>(
            &mut conditions,
            &[controller()],
            &policy,
            &models,
            &POLICY_COVARIANCE,
            &SETTINGS,
            true,
        )
        .unwrap()
        .unwrap();
        assert_eq!(conditions[0].duals.lambda_bias, vec![0.0; 2]);
        let covariance_kl = |v: f64| 0.5 * (v / 0.5 - 1.0 + (0.5 / v).ln());
        let expected = (covariance_kl(0.25) + covariance_kl(0.5)) / 2.0;
        assert_close(out[0], expected, 1e-12, "mean KL");
    }
}
