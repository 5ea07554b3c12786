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
use crate::kernels::axpy;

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
    let anchor = KlAnchor::new(prev);
    let mut work = KlWorkspace::new(prev.state_dim(), prev.action_dim());
    trajectory_kl_with(marginals, new, &anchor, &mut work)
}

/// [`trajectory_kl`] to a prepared anchor, on preallocated scratch.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
pub(crate) fn trajectory_kl_with(
    marginals: &StateActionMarginals,
    new: &LinearGaussianController,
    anchor: &KlAnchor<'_>,
    work: &mut KlWorkspace,
) -> Result<TrajectoryKl> {
    let mut per_step = expected_conditional_kl_with(
        marginals,
        new,
        "new controller",
        anchor,
        "previous controller",
        work,
    )?;
    per_step.iter_mut().for_each(|kl| *kl = kl.max(0.0));
    let total = per_step.iter().sum();
    Ok(TrajectoryKl { per_step, total })
}

/// What the KL needs of the previous controller alone: the controller and ln|Σp_t| of every
/// step. Built once per η search, as the previous controller does not change between the
/// trials of η.
pub(crate) struct KlAnchor<'a> {
    controller: &'a LinearGaussianController,
    /// ln|Σp_t| = 2 Σ_i ln Rp_t,ii.
    log_det: Vec<f64>,
}

impl<'a> KlAnchor<'a> {
    pub(crate) fn new(controller: &'a LinearGaussianController) -> Self {
        let du = controller.action_dim();
        let log_det = (0..controller.horizon())
            .map(|t| log_det_from_upper_cholesky(controller.chol_covariance(t), du))
            .collect();
        KlAnchor {
            controller,
            log_det,
        }
    }
}

/// Scratch of one KL evaluation (dX, dU sized), reusable across evaluations.
pub(crate) struct KlWorkspace {
    /// dU rounded up to a multiple of 4: the row length of `diff_cov_t` and `cross`, so
    /// that their rows are whole SIMD vectors (the entries past dU are never read).
    padded_du: usize,
    /// δ = μu - (Kp μx + kp), dU.
    delta: Vec<f64>,
    /// Kp μx, dU.
    prev_gain_mean: Vec<f64>,
    /// ΔK = Kn - Kp, dU x dX.
    gain_diff: Vec<f64>,
    /// ΔK S_xx, dU x dX.
    diff_cov: Vec<f64>,
    /// (ΔK S_xx)ᵀ, dX x dU (rows padded).
    diff_cov_t: Vec<f64>,
    /// Σ_j ΔK_aj (ΔK S_xx)_bj, dU x dU (rows padded).
    cross: Vec<f64>,
}

impl KlWorkspace {
    pub(crate) fn new(dx: usize, du: usize) -> Self {
        let padded_du = du.next_multiple_of(4);
        KlWorkspace {
            padded_du,
            delta: vec![0.0; du],
            prev_gain_mean: vec![0.0; du],
            gain_diff: vec![0.0; du * dx],
            diff_cov: vec![0.0; du * dx],
            diff_cov_t: vec![0.0; dx * padded_du],
            cross: vec![0.0; du * padded_du],
        }
    }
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
    let anchor = KlAnchor::new(prev);
    let mut work = KlWorkspace::new(prev.state_dim(), prev.action_dim());
    expected_conditional_kl_with(marginals, new, new_what, &anchor, prev_what, &mut work)
}

/// [`expected_conditional_kl`] to a prepared anchor, on preallocated scratch.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
fn expected_conditional_kl_with(
    marginals: &StateActionMarginals,
    new: &LinearGaussianController,
    new_what: &str,
    anchor: &KlAnchor<'_>,
    prev_what: &str,
    work: &mut KlWorkspace,
) -> Result<Vec<f64>> {
    check_marginals(new_what, marginals, new)?;
    check_marginals(prev_what, marginals, anchor.controller)?;
    // A plain loop rather than `map(..).collect()`, whose `fold` would be compiled on its own,
    // outside the caller's SIMD dispatch.
    let mut per_step = Vec::with_capacity(marginals.horizon);
    for t in 0..marginals.horizon {
        per_step.push(step_kl(marginals, new, anchor, work, t));
    }
    Ok(per_step)
}

/// kl_t of the module doc (unclamped) for one step `t`.
///
/// Every sum runs over its terms in the order of the plain formula, starting from -0.0 as
/// `Iterator::sum` does; the sums that do not depend on one another (one per action
/// component) are advanced together, so that their additions pipeline instead of each
/// waiting on the previous one.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
fn step_kl(
    marginals: &StateActionMarginals,
    new: &LinearGaussianController,
    anchor: &KlAnchor<'_>,
    w: &mut KlWorkspace,
    t: usize,
) -> f64 {
    let (dx, du) = (marginals.state_dim, marginals.action_dim);
    let d = dx + du;
    let (mu, sigma) = (marginals.mean_at(t), marginals.covariance_at(t));
    let prev = anchor.controller;
    let p = prev.precision(t);
    let (kp, bp) = (prev.gain(t), prev.bias(t));
    // δ_a = μu_a - (kp_a + Σ_j Kp_aj μx_j).
    w.prev_gain_mean.fill(-0.0);
    for (j, &m) in mu[..dx].iter().enumerate() {
        for (s, row) in w.prev_gain_mean.iter_mut().zip(kp.chunks_exact(dx)) {
            *s += row[j] * m;
        }
    }
    for a in 0..du {
        w.delta[a] = mu[dx + a] - (bp[a] + w.prev_gain_mean[a]);
    }
    for (g, (n, q)) in w.gain_diff.iter_mut().zip(new.gain(t).iter().zip(kp)) {
        *g = n - q;
    }
    // ΔK S_xx, then tr(Pp ΔK S_xx ΔKᵀ) = Σ_ab Pp_ab (ΔK S_xx)_b · ΔK_a.
    gemm(
        view_mut(&mut w.diff_cov, du, dx),
        false,
        view(&w.gain_diff, du, dx),
        view(sigma, d, d).submatrix(0, 0, dx, dx),
        1.0,
    );
    let pdu = w.padded_du;
    for (b, row) in w.diff_cov.chunks_exact(dx).enumerate() {
        for (j, &v) in row.iter().enumerate() {
            w.diff_cov_t[j * pdu + b] = v;
        }
    }
    // cross_ab = Σ_j ΔK_aj (ΔK S_xx)_bj, all a and b advanced together over j.
    w.cross.fill(-0.0);
    for (j, column) in w.diff_cov_t.chunks_exact(pdu).enumerate() {
        for (a, cross_a) in w.cross.chunks_exact_mut(pdu).enumerate() {
            axpy(cross_a, w.gain_diff[a * dx + j], column);
        }
    }
    let mut trace_x = 0.0;
    let mut quad = 0.0;
    for a in 0..du {
        for b in 0..du {
            trace_x += p[a * du + b] * w.cross[a * pdu + b];
            quad += w.delta[a] * p[a * du + b] * w.delta[b];
        }
    }
    let trace_u: f64 = new.covariance(t).iter().zip(p).map(|(c, q)| c * q).sum();
    0.5 * quad + 0.5 * trace_x + 0.5 * trace_u + 0.5 * anchor.log_det[t]
        - 0.5 * log_det_from_upper_cholesky(new.chol_covariance(t), du)
        - 0.5 * du as f64
}
