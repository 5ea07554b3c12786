//! Cost augmentation: the transform of a quadratic cost into the cost the KL-constrained
//! backward pass optimises for a given KL multiplier η, applied before the LQG.
//!
//! Both forms add η-weighted quadratic forms of -log p(u|x) of a controller (see
//! [`super::kl`]: M = [[KᵀPK, -KᵀP], [-PK, P]], v = [KᵀPk; -Pk]) to the cost and divide by
//! the total weight, so the backward pass works in "cost/η + KL" units.
//!
//! * Trajectory optimisation (`AlgorithmTrajOpt.compute_costs`), with the previous controller
//!   as the KL anchor and maximum-entropy weight `me`:
//!   `C̃_t = C_t/(η+me) + η/(η+me) M_t`, `c̃_t = c_t/(η+me) + η/(η+me) v_t`;
//!   value-function multiplier 1.
//! * BADMM (`AlgorithmBADMM.compute_costs`), with Lagrange multipliers λ_K, λ_k, the current
//!   controller (forms M, v), the policy linearisation (forms M^π, v^π, P = (R_πᵀR_π)⁻¹) and
//!   the policy weights ν_t: first `c_u -= λ_k`, `C_ux -= λ_K`, `C_xu -= λ_Kᵀ`, then
//!   `C̃_t = (C_t + η M_t + ν_t M^π_t) / (η + ν_t + me)` and likewise for c̃_t; the value
//!   function of t+1 is rescaled by `(ν_{t+1} + η)/(ν_t + η)` (without `me`, as the
//!   reference does).

use faer::traits::pulp::Arch;

use crate::badmm::BadmmDuals;
use crate::controller::LinearGaussianController;
use crate::error::{LfdError, Result};
use crate::kernels::dispatch;
use crate::quadratic_cost::QuadraticCost;

use super::kl::ControllerForms;

/// A cost transform for the KL-constrained backward pass.
pub trait CostAugmentation {
    /// (T, dX, dU) of the augmented cost.
    fn dims(&self) -> (usize, usize, usize);
    /// Writes the augmented Hessian C̃_t (d x d) and gradient c̃_t (d) of step `t` for KL
    /// multiplier `kl_multiplier` (η).
    fn augment_step(&self, kl_multiplier: f64, t: usize, hessian: &mut [f64], gradient: &mut [f64]);

    /// Writes C̃ [T, d, d] and c̃ [T, d] of every step.
    fn augment(&self, kl_multiplier: f64, hessian: &mut [f64], gradient: &mut [f64]) {
        let (horizon, dx, du) = self.dims();
        let d = dx + du;
        for t in 0..horizon {
            self.augment_step(
                kl_multiplier,
                t,
                &mut hessian[t * d * d..(t + 1) * d * d],
                &mut gradient[t * d..(t + 1) * d],
            );
        }
    }
    /// The factor by which the value function of step t+1 is scaled when forming Q_t.
    fn value_multiplier(&self, kl_multiplier: f64, t: usize) -> f64;
}

fn check_same_dims(what: &str, a: (usize, usize, usize), b: (usize, usize, usize)) -> Result<()> {
    if a != b {
        return Err(LfdError::shape(
            what,
            format!("{a:?} (the cost's T, dX, dU)"),
            format!("{b:?}"),
        ));
    }
    Ok(())
}

fn check_max_ent(max_entropy_weight: f64) -> Result<()> {
    if !(max_entropy_weight.is_finite() && max_entropy_weight >= 0.0) {
        return Err(LfdError::InvalidParameter {
            what: "max_ent_traj (maximum-entropy weight)".into(),
            reason: format!("must be finite and >= 0, got {max_entropy_weight}"),
        });
    }
    Ok(())
}

fn cost_dims(cost: &QuadraticCost) -> (usize, usize, usize) {
    (cost.horizon, cost.state_dim, cost.action_dim)
}

fn controller_dims(c: &LinearGaussianController) -> (usize, usize, usize) {
    (c.horizon(), c.state_dim(), c.action_dim())
}

fn forms_of(c: &LinearGaussianController) -> ControllerForms {
    let (t, dx, du) = controller_dims(c);
    let mut forms = ControllerForms::new(t, dx, du);
    let mut pk = vec![0.0; du * dx];
    forms.fill(c, &mut pk);
    forms
}

/// The trajectory-optimisation augmentation (module doc): cost/(η+me) plus η/(η+me) times
/// the KL terms to the previous controller.
pub struct TrajOptAugmentation<'a> {
    dims: (usize, usize, usize),
    cost: &'a QuadraticCost,
    anchor: ControllerForms,
    max_entropy_weight: f64,
}

impl<'a> TrajOptAugmentation<'a> {
    /// The augmentation of `cost` with KL anchor `previous` and max-entropy weight
    /// `max_entropy_weight` (`max_ent_traj`, 0 by default). The anchor's forms are computed
    /// once here.
    pub fn new(
        cost: &'a QuadraticCost,
        previous: &LinearGaussianController,
        max_entropy_weight: f64,
    ) -> Result<Self> {
        check_same_dims(
            "previous controller vs cost (T, dX, dU)",
            cost_dims(cost),
            controller_dims(previous),
        )?;
        check_max_ent(max_entropy_weight)?;
        Ok(TrajOptAugmentation {
            dims: cost_dims(cost),
            cost,
            anchor: forms_of(previous),
            max_entropy_weight,
        })
    }
}

impl CostAugmentation for TrajOptAugmentation<'_> {
    fn dims(&self) -> (usize, usize, usize) {
        self.dims
    }

    fn augment_step(
        &self,
        kl_multiplier: f64,
        t: usize,
        hessian: &mut [f64],
        gradient: &mut [f64],
    ) {
        let d = self.dims.1 + self.dims.2;
        // c/(η+me) as c·(1/(η+me)): within an ulp of the reference's division.
        let inv_denom = 1.0 / (kl_multiplier + self.max_entropy_weight);
        let kl_weight = kl_multiplier * inv_denom;
        let (hs, gs) = (t * d * d..(t + 1) * d * d, t * d..(t + 1) * d);
        // Vectorised at the CPU's SIMD level (elementwise, so the results do not depend on it).
        dispatch(
            Arch::new(),
            #[inline(always)]
            || {
                for ((h, c), m) in hessian
                    .iter_mut()
                    .zip(&self.cost.hessian[hs.clone()])
                    .zip(&self.anchor.m[hs.clone()])
                {
                    *h = c * inv_denom + kl_weight * m;
                }
                for ((g, c), v) in gradient
                    .iter_mut()
                    .zip(&self.cost.gradient[gs.clone()])
                    .zip(&self.anchor.v[gs.clone()])
                {
                    *g = c * inv_denom + kl_weight * v;
                }
            },
        )
    }

    fn value_multiplier(&self, _kl_multiplier: f64, _t: usize) -> f64 {
        1.0
    }
}

/// The BADMM augmentation (module doc): multiplier-shifted cost plus η times the KL terms to
/// the current controller plus ν_t times those to the policy linearisation, over
/// (η + ν_t + me).
pub struct BadmmAugmentation {
    dims: (usize, usize, usize),
    /// The cost with the Lagrange multipliers applied.
    shifted_hessian: Vec<f64>,
    shifted_gradient: Vec<f64>,
    current: ControllerForms,
    policy: ControllerForms,
    policy_weight: Vec<f64>,
    max_entropy_weight: f64,
}

impl BadmmAugmentation {
    /// The augmentation of `cost` with the current controller `current`, the policy's local
    /// linearisation `policy` (gains K_π, biases k_π, covariance S_π), the multipliers and
    /// policy weights in `duals`, and max-entropy weight `max_entropy_weight`.
    pub fn new(
        cost: &QuadraticCost,
        current: &LinearGaussianController,
        policy: &LinearGaussianController,
        duals: &BadmmDuals,
        max_entropy_weight: f64,
    ) -> Result<Self> {
        let dims = cost_dims(cost);
        check_same_dims(
            "current controller vs cost (T, dX, dU)",
            dims,
            controller_dims(current),
        )?;
        check_same_dims(
            "policy linearisation vs cost (T, dX, dU)",
            dims,
            controller_dims(policy),
        )?;
        check_same_dims("BADMM duals vs cost (T, dX, dU)", dims, duals.dims())?;
        check_max_ent(max_entropy_weight)?;
        let (t, dx, du) = dims;
        let d = dx + du;
        let mut shifted_hessian = cost.hessian.clone();
        let mut shifted_gradient = cost.gradient.clone();
        for s in 0..t {
            let h = &mut shifted_hessian[s * d * d..(s + 1) * d * d];
            let lk = duals.lambda_gain_at(s);
            for i in 0..du {
                for j in 0..dx {
                    h[(dx + i) * d + j] -= lk[i * dx + j];
                    h[j * d + dx + i] -= lk[i * dx + j];
                }
                shifted_gradient[s * d + dx + i] -= duals.lambda_bias_at(s)[i];
            }
        }
        Ok(BadmmAugmentation {
            dims,
            shifted_hessian,
            shifted_gradient,
            current: forms_of(current),
            policy: forms_of(policy),
            policy_weight: duals.policy_weight.clone(),
            max_entropy_weight,
        })
    }
}

impl CostAugmentation for BadmmAugmentation {
    fn dims(&self) -> (usize, usize, usize) {
        self.dims
    }

    fn augment_step(
        &self,
        kl_multiplier: f64,
        s: usize,
        hessian: &mut [f64],
        gradient: &mut [f64],
    ) {
        let d = self.dims.1 + self.dims.2;
        let wt = self.policy_weight[s];
        let inv_denom = 1.0 / (kl_multiplier + wt + self.max_entropy_weight);
        let (hs, ds) = (s * d * d..(s + 1) * d * d, s * d..(s + 1) * d);
        for (((h, c), m), p) in hessian
            .iter_mut()
            .zip(&self.shifted_hessian[hs.clone()])
            .zip(&self.current.m[hs.clone()])
            .zip(&self.policy.m[hs])
        {
            *h = (c + m * kl_multiplier + p * wt) * inv_denom;
        }
        for (((g, c), v), p) in gradient
            .iter_mut()
            .zip(&self.shifted_gradient[ds.clone()])
            .zip(&self.current.v[ds.clone()])
            .zip(&self.policy.v[ds])
        {
            *g = (c + v * kl_multiplier + p * wt) * inv_denom;
        }
    }

    fn value_multiplier(&self, kl_multiplier: f64, t: usize) -> f64 {
        if t + 1 < self.policy_weight.len() {
            (self.policy_weight[t + 1] + kl_multiplier) / (self.policy_weight[t] + kl_multiplier)
        } else {
            1.0
        }
    }
}
