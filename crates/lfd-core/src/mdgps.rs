//! The numerics of mirror-descent guided policy search (MDGPS; `AlgorithmMDGPS` of
//! cbfinn/gps) beyond what it shares with BADMM (docs/design.md 4.8).
//!
//! The C-step is the KL-constrained LQG of [`crate::lqg`] with the *policy's linearisation*
//! π̂ = (K^π, k^π, S^π) as the anchor of the KL bound and of the cost augmentation, which is
//! then the trajectory-optimisation form ([`crate::lqg::TrajOptAugmentation`]):
//!
//! ```text
//! C̃_t = (C_t + η M^π_t) / (η + me),   c̃_t = (c_t + η v^π_t) / (η + me)
//! M^π = [[K^πᵀ P K^π, -K^πᵀ P], [-P K^π, P]],   v^π = [K^πᵀ P k^π; -P k^π],   P = (S^π)⁻¹
//! ```
//!
//! (`AlgorithmMDGPS.compute_costs`), with no value-function multiplier. The step-size rule
//! (`AlgorithmMDGPS._stepadjust` and `Algorithm._set_new_mult`) is this module's: for every
//! condition m the Laplace estimates of the expected cost (no KL term, unlike BADMM's)
//!
//! ```text
//! L(p, model) = Σ_t cc_t + ½ tr(Σ̂_t C_t) + ½ μ_tᵀ C_t μ_t + c_tᵀ μ_t      (forward marginals of p)
//! prev_laplace_m   = L(π̂_prev, model_prev)     the policy the previous samples came from
//! prev_predicted_m = L(p_prev_new, model_prev)  the previous C-step's controller
//! cur_laplace_m    = L(π̂_cur, model_cur)       the policy now, under this iteration's fit
//! ```
//!
//! and the Monte-Carlo ones, the mean total cost of each iteration's samples (`prev_mc`,
//! `cur_mc`), are averaged over the conditions (one step for all of them, as the reference
//! says), and with the `laplace` rule (the default)
//!
//! ```text
//! predicted = prev_laplace - prev_predicted,   actual = prev_laplace - cur_laplace
//! ```
//!
//! (the `mc` rule puts prev_mc for prev_laplace and cur_mc for cur_laplace). Then every
//! condition's multiplier becomes
//!
//! ```text
//! r = clamp(predicted / (2 max(1e-4, predicted - actual)), 0.1, 5),  s ← max(min(r s, s_max), s_min)
//! ```
//!
//! Why: modelling the improvement as I(KL) = a KL + b KL² with a = predicted/KL and
//! b = (actual - predicted)/KL², its maximiser is KL' = r KL. Unlike BADMM's rule
//! ([`crate::badmm::StepSizeRule`]), the multiplier is not first lowered to the KL actually
//! taken.

use crate::controller::LinearGaussianController;
use crate::dynamics_model::LinearDynamics;
use crate::error::{check_finite, LfdError, Result};
use crate::lqg::forward_pass;
use crate::quadratic_cost::QuadraticCost;

/// Which estimate of the previous and current cost the step-size rule compares with the
/// prediction (the reference's `step_rule`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StepRule {
    /// The Laplace estimates of the policy's linearisation (the reference's default).
    #[default]
    Laplace,
    /// The mean total cost of the samples.
    MonteCarlo,
}

/// One condition's estimates of the step-size rule (module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostEstimates {
    /// L(π̂_prev, model_prev).
    pub previous_laplace: f64,
    /// The previous samples' mean total cost.
    pub previous_mc: f64,
    /// L(p_prev_new, model_prev).
    pub predicted: f64,
    /// L(π̂_cur, model_cur).
    pub current_laplace: f64,
    /// This iteration's samples' mean total cost.
    pub current_mc: f64,
}

/// L(controller, model) = Σ_t cc_t + ½ tr(Σ̂_t C_t) + ½ μ_tᵀ C_t μ_t + c_tᵀ μ_t under the
/// forward marginals of `controller` from x_0 ~ N(x0_mean, x0_covariance) (the reference's
/// `estimate_cost`, summed over t).
pub fn laplace_total_cost(
    controller: &LinearGaussianController,
    dynamics: &LinearDynamics,
    x0_mean: &[f64],
    x0_covariance: &[f64],
    cost: &QuadraticCost,
) -> Result<f64> {
    let marginals = forward_pass(controller, dynamics, x0_mean, x0_covariance)?;
    let per_step = crate::badmm::laplace_cost(&marginals, cost)?;
    let total = per_step.iter().sum::<f64>();
    check_finite("Laplace cost estimate", &[total])?;
    Ok(total)
}

/// r = clamp(predicted / (2 max(1e-4, predicted - actual)), 0.1, 5) from every condition's
/// estimates, averaged over the conditions first (module doc).
pub fn step_ratio(estimates: &[CostEstimates], rule: StepRule) -> Result<f64> {
    if estimates.is_empty() {
        return Err(LfdError::InvalidParameter {
            what: "MDGPS step-size estimates".into(),
            reason: "need at least one condition".into(),
        });
    }
    let mean = |f: fn(&CostEstimates) -> f64| {
        estimates.iter().map(f).sum::<f64>() / estimates.len() as f64
    };
    let predicted_cost = mean(|e| e.predicted);
    let (previous, current) = match rule {
        StepRule::Laplace => (mean(|e| e.previous_laplace), mean(|e| e.current_laplace)),
        StepRule::MonteCarlo => (mean(|e| e.previous_mc), mean(|e| e.current_mc)),
    };
    check_finite(
        "MDGPS step-size estimates",
        &[previous, predicted_cost, current],
    )?;
    let predicted = previous - predicted_cost;
    let actual = previous - current;
    Ok((predicted / (2.0 * (predicted - actual).max(1e-4))).clamp(0.1, 5.0))
}

/// s ← max(min(r s, s_max), s_min) (the reference's `_set_new_mult`, in its order of min and
/// max).
pub fn next_step_mult(ratio: f64, step_mult: f64, min_step_mult: f64, max_step_mult: f64) -> f64 {
    (ratio * step_mult).min(max_step_mult).max(min_step_mult)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn estimates(prev: f64, predicted: f64, current: f64) -> CostEstimates {
        CostEstimates {
            previous_laplace: prev,
            previous_mc: prev + 1.0,
            predicted,
            current_laplace: current,
            current_mc: current + 1.0,
        }
    }

    #[test]
    fn ratio_is_the_quadratic_models_maximiser_clamped() {
        // Predicted 4, actual 3: r = 4 / (2 * 1) = 2.
        let e = [estimates(10.0, 6.0, 7.0)];
        assert_eq!(step_ratio(&e, StepRule::Laplace).unwrap(), 2.0);
        // Same with the Monte-Carlo costs, which are 1 higher: predicted 5, actual 3.
        assert_eq!(step_ratio(&e, StepRule::MonteCarlo).unwrap(), 1.25);
        // Actual better than predicted: the floor 1e-4 makes r large, clamped at 5.
        let e = [estimates(10.0, 6.0, 5.0)];
        assert_eq!(step_ratio(&e, StepRule::Laplace).unwrap(), 5.0);
        // Far worse than before: r = 4 / (2 * 94), clamped at 0.1.
        let e = [estimates(10.0, 6.0, 100.0)];
        assert_eq!(step_ratio(&e, StepRule::Laplace).unwrap(), 0.1);
    }

    #[test]
    fn conditions_are_averaged_before_the_ratio() {
        let e = [estimates(10.0, 6.0, 7.0), estimates(20.0, 18.0, 15.0)];
        // Means: previous 15, predicted 12, current 11: predicted 3, actual 4 -> 5.
        assert_eq!(step_ratio(&e, StepRule::Laplace).unwrap(), 5.0);
        assert!(step_ratio(&[], StepRule::Laplace).is_err());
        assert!(step_ratio(&[estimates(f64::NAN, 1.0, 1.0)], StepRule::Laplace).is_err());
    }

    #[test]
    fn multiplier_is_bounded() {
        assert_eq!(next_step_mult(2.0, 1.5, 0.01, 10.0), 3.0);
        assert_eq!(next_step_mult(5.0, 3.0, 0.01, 10.0), 10.0);
        assert_eq!(next_step_mult(0.1, 0.05, 0.01, 10.0), 0.01);
    }
}
