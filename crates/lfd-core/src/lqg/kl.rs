//! KL divergence between two linear-Gaussian controllers under a state-action marginal
//! (`traj_distr_kl` of cbfinn/gps), and the quadratic forms of -log p(u|x) it is built from.
//!
//! For a controller (K, k, Σ) with precision P = Σ⁻¹, -log p(u|x) is, up to constants,
//! ½ yᵀ M y + vᵀ y + c over y = [x; u] with
//!
//! ```text
//! M = [[Kᵀ P K, -Kᵀ P], [-P K, P]],   v = [Kᵀ P k; -P k],   c = ½ kᵀ P k
//! ```
//!
//! With μ_t, Σ̂_t the marginals of the *new* controller, the expected
//! KL(p_new(u|x) ‖ p_prev(u|x)) at step t is
//!
//! ```text
//! kl_t = max(0, -½ μᵀ(Mn-Mp)μ - μᵀ(vn-vp) - cn + cp - ½ tr(Σ̂ (Mn-Mp)) - ½ ln|Σn| + ½ ln|Σp|)
//! ```
//!
//! clamped at 0 per step as the reference does; the total is the sum of the clamped steps.

use crate::controller::LinearGaussianController;
use crate::error::{LfdError, Result};

use crate::kernels::dot;

use super::dense::{gemm, view, view_mut};
use super::forward::StateActionMarginals;

/// Writes M and v (see the module doc) of step `t` of `controller` into `m` (d x d) and `v`
/// (d), using `pk` (dU x dX) as scratch; returns c = ½ kᵀ P k.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
fn controller_quadratic_form(
    controller: &LinearGaussianController,
    t: usize,
    pk: &mut [f64],
    m: &mut [f64],
    v: &mut [f64],
) -> f64 {
    let (gain, bias, precision) = (
        controller.gain(t),
        controller.bias(t),
        controller.precision(t),
    );
    let (dx, du) = (controller.state_dim(), controller.action_dim());
    let d = dx + du;
    let p = view(precision, du, du);
    let k_mat = view(gain, du, dx);
    gemm(view_mut(pk, du, dx), false, p, k_mat, 1.0);
    {
        let mut full = view_mut(m, d, d);
        let (top, bottom) = full.as_mut().split_at_row_mut(dx);
        let (mxx, mut mxu) = top.split_at_col_mut(dx);
        // Kᵀ P K = Kᵀ (P K).
        gemm(mxx, false, k_mat.transpose(), view(pk, du, dx), 1.0);
        let (mut mux, mut muu) = bottom.split_at_col_mut(dx);
        let pk_view = view(pk, du, dx);
        for i in 0..du {
            for j in 0..dx {
                mux[(i, j)] = -pk_view[(i, j)];
                mxu[(j, i)] = -pk_view[(i, j)];
            }
            for j in 0..du {
                muu[(i, j)] = precision[i * du + j];
            }
        }
    }
    // v = [Kᵀ P k; -P k], c = ½ kᵀ P k.
    let (vx, vu) = v.split_at_mut(dx);
    for i in 0..du {
        vu[i] = -(0..du)
            .map(|j| precision[i * du + j] * bias[j])
            .sum::<f64>();
    }
    for (j, vxj) in vx.iter_mut().enumerate() {
        *vxj = -(0..du).map(|i| gain[i * dx + j] * vu[i]).sum::<f64>();
    }
    -0.5 * bias.iter().zip(vu.iter()).map(|(b, q)| b * q).sum::<f64>()
}

/// ln|Σ| = 2 Σ_i ln R_ii from the upper Cholesky factor R (n x n).
pub(crate) fn log_det_from_upper_cholesky(r: &[f64], n: usize) -> f64 {
    2.0 * (0..n).map(|i| r[i * n + i].ln()).sum::<f64>()
}

/// The quadratic forms (M_t, v_t, c_t) and ln|Σ_t| of every step of one controller.
pub(crate) struct ControllerForms {
    pub(crate) m: Vec<f64>,
    pub(crate) v: Vec<f64>,
    pub(crate) c: Vec<f64>,
    pub(crate) log_det: Vec<f64>,
}

impl ControllerForms {
    pub(crate) fn new(horizon: usize, dx: usize, du: usize) -> Self {
        let d = dx + du;
        ControllerForms {
            m: vec![0.0; horizon * d * d],
            v: vec![0.0; horizon * d],
            c: vec![0.0; horizon],
            log_det: vec![0.0; horizon],
        }
    }

    /// Fills the forms of `controller` (its precision is Σ⁻¹ = (RᵀR)⁻¹), reusing `pk`
    /// (dU x dX) as scratch.
    #[inline(always)] // compiled at the SIMD level of the dispatching caller
    pub(crate) fn fill(&mut self, controller: &LinearGaussianController, pk: &mut [f64]) {
        let (dx, du) = (controller.state_dim(), controller.action_dim());
        let d = dx + du;
        for t in 0..controller.horizon() {
            self.c[t] = controller_quadratic_form(
                controller,
                t,
                pk,
                &mut self.m[t * d * d..(t + 1) * d * d],
                &mut self.v[t * d..(t + 1) * d],
            );
            self.log_det[t] = log_det_from_upper_cholesky(controller.chol_covariance(t), du);
        }
    }
}

/// Per-step clamped KL values and their sum.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryKl {
    /// kl_t, clamped at 0 (see the module doc).
    pub per_step: Vec<f64>,
    /// Σ_t kl_t.
    pub total: f64,
}

/// Checks that marginals and a controller share T, dX, dU.
fn check_marginals(marginals: &StateActionMarginals, c: &LinearGaussianController) -> Result<()> {
    let a = (marginals.horizon, marginals.state_dim, marginals.action_dim);
    let b = (c.horizon(), c.state_dim(), c.action_dim());
    if a != b {
        return Err(LfdError::shape(
            "controller vs marginals (T, dX, dU)",
            format!("{a:?} (the marginals)"),
            format!("{b:?}"),
        ));
    }
    Ok(())
}

/// E_{p(x,u) = marginals}[KL(new(u|x) ‖ prev(u|x))] per step and in total (module doc).
/// The marginals should be the forward pass of `new` for this to be a true KL.
pub fn trajectory_kl(
    marginals: &StateActionMarginals,
    new: &LinearGaussianController,
    prev: &LinearGaussianController,
) -> Result<TrajectoryKl> {
    check_marginals(marginals, new)?;
    check_marginals(marginals, prev)?;
    let (t, dx, du) = (marginals.horizon, marginals.state_dim, marginals.action_dim);
    let mut pk = vec![0.0; du * dx];
    let mut new_forms = ControllerForms::new(t, dx, du);
    let mut prev_forms = ControllerForms::new(t, dx, du);
    new_forms.fill(new, &mut pk);
    prev_forms.fill(prev, &mut pk);
    let mut per_step = vec![0.0; t];
    let total = kl_from_forms(marginals, &new_forms, &prev_forms, &mut per_step);
    Ok(TrajectoryKl { per_step, total })
}

/// The clamped per-step KLs into `per_step` from precomputed forms; returns their sum.
/// The row sums run with independent accumulators ([`dot`]).
#[inline(always)] // compiled at the SIMD level of the dispatching caller
pub(crate) fn kl_from_forms(
    marginals: &StateActionMarginals,
    new: &ControllerForms,
    prev: &ControllerForms,
    per_step: &mut [f64],
) -> f64 {
    let d = marginals.dim();
    let mut total = 0.0;
    let mut diff_row = vec![0.0; d];
    let diff_row = &mut diff_row[..];
    for (t, out) in per_step.iter_mut().enumerate().take(marginals.horizon) {
        let mu = marginals.mean_at(t);
        let sigma = marginals.covariance_at(t);
        let mn = &new.m[t * d * d..(t + 1) * d * d];
        let mp = &prev.m[t * d * d..(t + 1) * d * d];
        let (mut quad, mut trace) = (0.0, 0.0);
        for i in 0..d {
            let (rn, rp) = (&mn[i * d..(i + 1) * d], &mp[i * d..(i + 1) * d]);
            for ((x, a), b) in diff_row.iter_mut().zip(rn).zip(rp) {
                *x = a - b;
            }
            // tr(Σ̂ ΔM) = Σ_ij Σ̂_ij ΔM_ji, and ΔM is symmetric.
            trace += dot(&sigma[i * d..(i + 1) * d], diff_row);
            quad += mu[i] * dot(diff_row, mu);
        }
        let lin: f64 = (0..d)
            .map(|i| mu[i] * (new.v[t * d + i] - prev.v[t * d + i]))
            .sum();
        let kl = -0.5 * quad - lin - new.c[t] + prev.c[t] - 0.5 * trace - 0.5 * new.log_det[t]
            + 0.5 * prev.log_det[t];
        *out = kl.max(0.0);
        total += *out;
    }
    total
}
