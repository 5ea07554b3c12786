//! The step-size rule of BADMM guided policy search (`AlgorithmBADMM._stepadjust`,
//! `_estimate_cost` and `Algorithm._set_new_mult` of cbfinn/gps).
//!
//! Laplace estimates under the forward marginals μ_t, Σ̂_t of a controller (K, k, Σ):
//!
//! ```text
//! cost_t = cc_t + ½ tr(Σ̂_t C_t) + ½ μ_tᵀ C_t μ_t + c_tᵀ μ_t
//! kl_t   = ½ δᵀ P^π δ + ½ tr(Σ P^π) + ½ tr(S_xx K̄ᵀ P^π K̄) + ½ ln|Σ^π| - ½ ln|Σ| - ½ dU
//! ```
//!
//! with δ = μ_u - (K^π μ_x + k^π), K̄ = K - K^π and P^π = (Σ^π)⁻¹ of the policy
//! linearisation: the expected KL(controller ‖ policy linearisation). (The reference adds
//! +½ dU instead of -½ dU; the constant cancels in the improvements below.)
//!
//! The objective is J = Σ_t cost_t + Σ_t ν_t kl_t. With J_prev (previous controller,
//! previous dynamics), J_pred (new controller, previous dynamics) and J_act (new controller,
//! new dynamics), predicted = J_prev - J_pred and actual = J_prev - J_act; the multiplier is
//! first lowered to the KL step actually taken, s ← max(min(s, KL_last/(ε_base T)), s_min),
//! then
//!
//! ```text
//! r = clamp(predicted / (2 max(1e-4, predicted - actual)), 0.1, 5),  s ← clamp(r s, s_min, s_max)
//! ```

use crate::controller::LinearGaussianController;
use crate::error::{check_finite, LfdError, Result};
use crate::lqg::forward::StateActionMarginals;
use crate::lqg::kl::expected_conditional_kl;
use crate::quadratic_cost::QuadraticCost;

fn check_dims(what: &str, m: &StateActionMarginals, b: (usize, usize, usize)) -> Result<()> {
    let a = (m.horizon, m.state_dim, m.action_dim);
    if a != b {
        return Err(LfdError::shape(
            what,
            format!("{a:?} (the marginals' T, dX, dU)"),
            format!("{b:?}"),
        ));
    }
    Ok(())
}

/// cost_t under the marginals (module doc).
pub fn laplace_cost(marginals: &StateActionMarginals, cost: &QuadraticCost) -> Result<Vec<f64>> {
    check_dims(
        "cost vs marginals (T, dX, dU)",
        marginals,
        (cost.horizon, cost.state_dim, cost.action_dim),
    )?;
    let d = marginals.dim();
    Ok((0..marginals.horizon)
        .map(|t| {
            let (mu, sigma) = (marginals.mean_at(t), marginals.covariance_at(t));
            let (h, g) = (cost.hessian_at(t), cost.gradient_at(t));
            let mut v = cost.constant[t];
            for i in 0..d {
                let mut hmu = 0.0;
                for j in 0..d {
                    v += 0.5 * sigma[i * d + j] * h[i * d + j];
                    hmu += h[i * d + j] * mu[j];
                }
                v += 0.5 * mu[i] * hmu + g[i] * mu[i];
            }
            v
        })
        .collect())
}

/// kl_t of `controller` to the policy linearisation `policy` under the marginals of
/// `controller` (module doc).
pub fn laplace_policy_kl(
    marginals: &StateActionMarginals,
    controller: &LinearGaussianController,
    policy: &LinearGaussianController,
) -> Result<Vec<f64>> {
    expected_conditional_kl(
        marginals,
        controller,
        "controller",
        policy,
        "policy linearisation",
    )
}

/// J = Σ_t cost_t + Σ_t ν_t kl_t (module doc).
pub fn laplace_objective(cost: &[f64], policy_kl: &[f64], policy_weight: &[f64]) -> Result<f64> {
    if policy_kl.len() != cost.len() || policy_weight.len() != cost.len() {
        return Err(LfdError::shape(
            "Laplace objective terms",
            format!("{} steps each", cost.len()),
            format!("kl {}, weights {}", policy_kl.len(), policy_weight.len()),
        ));
    }
    check_finite("Laplace cost", cost)?;
    check_finite("Laplace policy KL", policy_kl)?;
    check_finite("policy weights", policy_weight)?;
    Ok(cost.iter().sum::<f64>()
        + policy_kl
            .iter()
            .zip(policy_weight)
            .map(|(k, w)| k * w)
            .sum::<f64>())
}

/// Bounds of the step-size multiplier (`min_step_mult` 0.01, `max_step_mult` 10 by default)
/// and the base KL step ε_base (`kl_step`, 0.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSizeRule {
    pub base_kl_step: f64,
    pub min_step_mult: f64,
    pub max_step_mult: f64,
}

impl Default for StepSizeRule {
    fn default() -> Self {
        StepSizeRule {
            base_kl_step: 0.2,
            min_step_mult: 0.01,
            max_step_mult: 10.0,
        }
    }
}

/// The three objective estimates the rule compares (module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectiveEstimates {
    /// J of the previous controller under the previous dynamics.
    pub previous: f64,
    /// J of the new controller under the previous dynamics.
    pub predicted_new: f64,
    /// J of the new controller under the new dynamics.
    pub actual_new: f64,
}

impl StepSizeRule {
    /// The next multiplier from the current `step_mult`, the KL of the last controller
    /// update `last_kl_step` and the objective estimates (module doc).
    pub fn next_step_mult(
        &self,
        step_mult: f64,
        last_kl_step: f64,
        horizon: usize,
        estimates: ObjectiveEstimates,
    ) -> Result<f64> {
        check_finite(
            "step-size inputs",
            &[
                step_mult,
                last_kl_step,
                estimates.previous,
                estimates.predicted_new,
                estimates.actual_new,
            ],
        )?;
        if self.base_kl_step.is_nan()
            || self.base_kl_step <= 0.0
            || self.min_step_mult.is_nan()
            || self.min_step_mult <= 0.0
            || self.min_step_mult > self.max_step_mult
            || horizon == 0
        {
            return Err(LfdError::InvalidParameter {
                what: "step-size rule".into(),
                reason: format!(
                    "need base_kl_step > 0, 0 < min_step_mult <= max_step_mult, T > 0; got {self:?}, T={horizon}"
                ),
            });
        }
        let predicted = estimates.previous - estimates.predicted_new;
        let actual = estimates.previous - estimates.actual_new;
        let mut mult = step_mult;
        let actual_step = last_kl_step / (self.base_kl_step * horizon as f64);
        if actual_step < mult {
            mult = actual_step.max(self.min_step_mult);
        }
        let ratio = (predicted / (2.0 * (predicted - actual).max(1e-4))).clamp(0.1, 5.0);
        Ok((ratio * mult).clamp(self.min_step_mult, self.max_step_mult))
    }
}
