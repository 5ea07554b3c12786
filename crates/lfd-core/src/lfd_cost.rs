//! The LfD cost of one controller (docs/design.md 4.2): with normalised correspondence weights
//! ω_it (Σ_i ω_it = 1) and precisions P_i = Σ_i⁻¹,
//!
//! ```text
//! ℓ_t(x, u) = Σ_i ω_it ½ (x̄ - μ_it)ᵀ P_i (x̄ - μ_it) + ½ uᵀ R u,   R = r I,
//! ```
//!
//! expanded exactly to ℓ_t = ½ yᵀ C_t y + c_tᵀ y + cc_t over y = [x; u]:
//!
//! ```text
//! C_t[x̄, x̄] = Σ_i ω_it P_i,   c_t[x̄] = −Σ_i ω_it P_i μ_it,
//! cc_t = Σ_i ω_it ½ μ_itᵀ P_i μ_it,   C_t[u, u] = R,
//! ```
//!
//! and zero elsewhere.

use crate::demo_targets::DemoTargets;
use crate::error::{check_finite, check_finite_len, LfdError, Result};
use crate::layout::StateLayout;
use crate::quadratic_cost::QuadraticCost;
use crate::sample::Sample;

/// The quadratic expansion of the module doc for one controller. `weights` are ω [T, D]
/// (e.g. rows of [`crate::correspondence::Correspondence::normalised_at`]), `action_penalty`
/// is r >= 0.
pub fn lfd_cost(
    layout: &StateLayout,
    targets: &DemoTargets,
    weights: &[f64],
    action_penalty: f64,
) -> Result<QuadraticCost> {
    let (t_len, d_len, k) = (targets.horizon(), targets.count(), targets.object_dim());
    let range = layout.object_range();
    if range.len() != k {
        return Err(LfdError::shape(
            "object-centric block of the state layout",
            format!("{k} numbers like the demonstrations"),
            range.len(),
        ));
    }
    check_finite_len("LfD cost weights", weights, t_len * d_len)?;
    if let Some(i) = weights.iter().position(|&w| w < 0.0) {
        return Err(LfdError::InvalidParameter {
            what: "LfD cost weights".into(),
            reason: format!("weight {i} is {}, expected non-negative", weights[i]),
        });
    }
    if !(action_penalty.is_finite() && action_penalty >= 0.0) {
        return Err(LfdError::InvalidParameter {
            what: "action_penalty".into(),
            reason: format!("must be finite and non-negative, got {action_penalty}"),
        });
    }
    let (dx, du) = (layout.state_dim(), layout.action_dim());
    let d = dx + du;
    let mut cost = QuadraticCost::zeros(t_len, dx, du);
    let mut p_mu = vec![0.0; k];
    for t in 0..t_len {
        let hessian = &mut cost.hessian[t * d * d..(t + 1) * d * d];
        let gradient = &mut cost.gradient[t * d..(t + 1) * d];
        let mut constant = 0.0;
        for i in 0..d_len {
            let w = weights[t * d_len + i];
            if w == 0.0 {
                continue;
            }
            let p = targets.precision(i);
            let mu = targets.mean(t, i);
            for (r, pm) in p_mu.iter_mut().enumerate() {
                *pm = (0..k).map(|c| p[r * k + c] * mu[c]).sum();
            }
            for r in 0..k {
                let row = (range.start + r) * d + range.start;
                for c in 0..k {
                    hessian[row + c] += w * p[r * k + c];
                }
                gradient[range.start + r] -= w * p_mu[r];
                constant += 0.5 * w * mu[r] * p_mu[r];
            }
        }
        for a in dx..d {
            hessian[a * d + a] = action_penalty;
        }
        cost.constant[t] = constant;
    }
    Ok(cost)
}

/// Σ_t ℓ_t(x_t, u_t) of a sample under a quadratic cost of the same sizes.
pub fn sample_cost(cost: &QuadraticCost, sample: &Sample) -> Result<f64> {
    if sample.horizon() != cost.horizon
        || sample.state_dim() != cost.state_dim
        || sample.action_dim() != cost.action_dim
    {
        return Err(LfdError::shape(
            "sample for the cost",
            format!(
                "T={}, dX={}, dU={}",
                cost.horizon, cost.state_dim, cost.action_dim
            ),
            format!(
                "T={}, dX={}, dU={}",
                sample.horizon(),
                sample.state_dim(),
                sample.action_dim()
            ),
        ));
    }
    check_finite("sample", sample.states())?;
    let mut y = vec![0.0; cost.dim()];
    let mut total = 0.0;
    for t in 0..cost.horizon {
        y[..cost.state_dim].copy_from_slice(sample.state(t));
        y[cost.state_dim..].copy_from_slice(sample.action(t));
        total += cost.evaluate(t, &y);
    }
    Ok(total)
}
