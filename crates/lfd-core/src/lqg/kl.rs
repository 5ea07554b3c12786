//! KL divergence between two linear-Gaussian controllers under a state-action marginal, and
//! the quadratic forms of -log p(u|x) that the cost augmentation is built from.
//!
//! For a controller (K, k, Σ) with precision P = Σ⁻¹, -log p(u|x) is, up to constants,
//! ½ yᵀ M y + vᵀ y + c over y = [x; u] with
//!
//! ```text
//! M = [[Kᵀ P K, -Kᵀ P], [-P K, P]],   v = [Kᵀ P k; -P k],   c = ½ kᵀ P k
//! ```
//!
//! With μ_t = [μx; μu], Σ̂_t the forward marginals of the *new* controller (so that
//! μu = Kn μx + kn), the expected KL(p_new(u|x) ‖ p_prev(u|x)) at step t is written from the
//! controllers' differences (`traj_distr_kl_alt` of cbfinn/gps):
//!
//! ```text
//! kl_t = ½ δᵀ Pp δ + ½ tr(S_xx ΔKᵀ Pp ΔK) + ½ tr(Pp Σn) - ½ dU + ½ ln|Σp| - ½ ln|Σn|,
//! δ = μu - (Kp μx + kp),   ΔK = Kn - Kp,   S_xx the state block of Σ̂_t,
//! ```
//!
//! clamped at 0 per step as the reference does; the total is the sum of the clamped steps.
//! It equals the reference's `traj_distr_kl`, which expands the same expectation into
//! -½ μᵀ(Mn-Mp)μ - μᵀ(vn-vp) - cn + cp - ½ tr(Σ̂ (Mn-Mp)) - ½ ln|Σn| + ½ ln|Σp|. Every
//! term here is non-negative, whereas that expansion subtracts quadratic forms of the
//! marginals, so when Σ̂ is large the difference loses its digits (at a state variance of
//! 2⁶⁶ it gives 1.0 for an exact 0.5; see `tests/lqg_properties.rs`).

use crate::controller::LinearGaussianController;
use crate::error::{LfdError, Result};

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

/// The quadratic forms (M_t, v_t, c_t) of every step of one controller.
pub(crate) struct ControllerForms {
    pub(crate) m: Vec<f64>,
    pub(crate) v: Vec<f64>,
    pub(crate) c: Vec<f64>,
}

impl ControllerForms {
    pub(crate) fn new(horizon: usize, dx: usize, du: usize) -> Self {
        let d = dx + du;
        ControllerForms {
            m: vec![0.0; horizon * d * d],
            v: vec![0.0; horizon * d],
            c: vec![0.0; horizon],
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
fn check_marginals(
    what: &str,
    marginals: &StateActionMarginals,
    c: &LinearGaussianController,
) -> Result<()> {
    let a = (marginals.horizon, marginals.state_dim, marginals.action_dim);
    let b = (c.horizon(), c.state_dim(), c.action_dim());
    if a != b {
        return Err(LfdError::shape(
            &format!("{what} vs marginals (T, dX, dU)"),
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
    let mut per_step = expected_conditional_kl(
        marginals,
        new,
        "new controller",
        prev,
        "previous controller",
    )?;
    per_step.iter_mut().for_each(|kl| *kl = kl.max(0.0));
    let total = per_step.iter().sum();
    Ok(TrajectoryKl { per_step, total })
}

/// The unclamped kl_t of the module doc for every step: the expected KL from `new` to `prev`
/// under `marginals`, the forward marginals of `new`. `new_what` and `prev_what` name the
/// two controllers in shape errors.
pub(crate) fn expected_conditional_kl(
    marginals: &StateActionMarginals,
    new: &LinearGaussianController,
    new_what: &str,
    prev: &LinearGaussianController,
    prev_what: &str,
) -> Result<Vec<f64>> {
    check_marginals(new_what, marginals, new)?;
    check_marginals(prev_what, marginals, prev)?;
    let (dx, du) = (marginals.state_dim, marginals.action_dim);
    let d = dx + du;
    let mut delta = vec![0.0; du];
    let mut gain_diff = vec![0.0; du * dx];
    let mut diff_cov = vec![0.0; du * dx];
    Ok((0..marginals.horizon)
        .map(|t| {
            let (mu, sigma) = (marginals.mean_at(t), marginals.covariance_at(t));
            let p = prev.precision(t);
            let (kp, bp) = (prev.gain(t), prev.bias(t));
            for a in 0..du {
                let prev_mean: f64 = bp[a] + (0..dx).map(|j| kp[a * dx + j] * mu[j]).sum::<f64>();
                delta[a] = mu[dx + a] - prev_mean;
            }
            for (g, (n, q)) in gain_diff.iter_mut().zip(new.gain(t).iter().zip(kp)) {
                *g = n - q;
            }
            // ΔK S_xx, then tr(Pp ΔK S_xx ΔKᵀ) = Σ_ab Pp_ab (ΔK S_xx)_b · ΔK_a.
            gemm(
                view_mut(&mut diff_cov, du, dx),
                false,
                view(&gain_diff, du, dx),
                view(sigma, d, d).submatrix(0, 0, dx, dx),
                1.0,
            );
            let mut trace_x = 0.0;
            let mut quad = 0.0;
            for a in 0..du {
                for b in 0..du {
                    let gs: f64 = (0..dx)
                        .map(|j| diff_cov[b * dx + j] * gain_diff[a * dx + j])
                        .sum();
                    trace_x += p[a * du + b] * gs;
                    quad += delta[a] * p[a * du + b] * delta[b];
                }
            }
            let trace_u: f64 = new.covariance(t).iter().zip(p).map(|(c, q)| c * q).sum();
            0.5 * quad
                + 0.5 * trace_x
                + 0.5 * trace_u
                + 0.5 * log_det_from_upper_cholesky(prev.chol_covariance(t), du)
                - 0.5 * log_det_from_upper_cholesky(new.chol_covariance(t), du)
                - 0.5 * du as f64
        })
        .collect())
}
