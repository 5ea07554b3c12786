//! Backward pass of the KL-constrained LQG (`TrajOptLQRPython.backward` of cbfinn/gps).
//!
//! For t = T-1 … 0, with the augmented cost (C̃_t, c̃_t) of a [`CostAugmentation`] at η and
//! its value-function multiplier m_t:
//!
//! ```text
//! Q_t = sym(C̃_t + m_t F_tᵀ V_{t+1} F_t),   q_t = c̃_t + m_t F_tᵀ (v_{t+1} + V_{t+1} f_t)
//! Q_uu = RᵀR (upper Cholesky),  Σ_t = R⁻¹R⁻ᵀ,  K_t = -Q_uu⁻¹ Q_ux,  k_t = -Q_uu⁻¹ q_u
//! V_t = sym(Q_xx + Q_xu K_t),   v_t = q_x + Q_xu k_t
//! ```
//!
//! If some Q_uu is not positive definite the whole sweep restarts with η = η_in + δ, δ
//! starting at 1e-4 and doubling after each retry; once η reaches 1e16 the pass fails with
//! [`LfdError::EtaLimit`] naming the condition and the failing step.

use crate::controller::LinearGaussianController;
use crate::dynamics_model::LinearDynamics;
use crate::error::{LfdError, Result};
use crate::linalg::{cholesky_upper, inverse_from_upper_cholesky};

use super::augment::CostAugmentation;
use super::dense::{
    gemm, gemm_upper, gemv, gemv_t, mirror_upper, symmetrize, symmetrize_upper, view, view_mut,
};

/// The first η increment after a non-positive-definite Q_uu (`del0`).
pub const ETA_INCREMENT_START: f64 = 1e-4;
/// The η at which the backward pass gives up (the reference's literal `1e16`).
pub const ETA_LIMIT: f64 = 1e16;

/// The result of a backward pass.
#[derive(Debug, Clone)]
pub struct BackwardResult {
    /// The new controller.
    pub controller: LinearGaussianController,
    /// The KL multiplier η the successful sweep used (the input if no retry was needed).
    pub kl_multiplier: f64,
    /// η of every sweep, in order (the last is `kl_multiplier`).
    pub etas_tried: Vec<f64>,
}

/// The local arrays of the successful sweep, for inspection and testing.
#[derive(Debug, Clone, PartialEq)]
pub struct BackwardTrace {
    /// Augmented cost C̃ [T, d, d].
    pub cost_hessian: Vec<f64>,
    /// Augmented cost c̃ [T, d].
    pub cost_gradient: Vec<f64>,
    /// Q_t [T, d, d] (symmetrised).
    pub q_hessian: Vec<f64>,
    /// q_t [T, d].
    pub q_gradient: Vec<f64>,
    /// V_t [T, dX, dX] (symmetrised).
    pub value_hessian: Vec<f64>,
    /// v_t [T, dX].
    pub value_gradient: Vec<f64>,
}

/// Buffers of the backward pass, allocated once per call (or once per dual gradient descent).
pub(crate) struct BackwardWorkspace {
    dims: (usize, usize, usize),
    q_hessian: Vec<f64>,
    q_gradient: Vec<f64>,
    /// V_t and V_{t+1} [2, dX, dX], step t in slot [`value_slot`]`(t)`: a step reads only
    /// the value function of the step after it (the trace, when kept, holds every step's).
    value_hessian: Vec<f64>,
    /// v_t and v_{t+1} [2, dX], as `value_hessian`.
    value_gradient: Vec<f64>,
    /// V_{t+1} F_t, dX x d.
    vf: Vec<f64>,
    /// v_{t+1} + V_{t+1} f_t, dX.
    vf_offset: Vec<f64>,
    quu: Vec<f64>,
    chol: Vec<f64>,
    /// 1 / R_ii of `chol`, for the two solves of a step.
    inv_diag: Vec<f64>,
    chol_inv: Vec<f64>,
    /// The trace of the sweep, kept only when asked for.
    trace: Option<BackwardTrace>,
    gain: Vec<f64>,
    bias: Vec<f64>,
    covariance: Vec<f64>,
}

impl BackwardWorkspace {
    pub(crate) fn new(horizon: usize, dx: usize, du: usize, keep_trace: bool) -> Self {
        let d = dx + du;
        BackwardWorkspace {
            dims: (horizon, dx, du),
            q_hessian: vec![0.0; d * d],
            q_gradient: vec![0.0; d],
            value_hessian: vec![0.0; 2 * dx * dx],
            value_gradient: vec![0.0; 2 * dx],
            vf: vec![0.0; dx * d],
            vf_offset: vec![0.0; dx],
            quu: vec![0.0; du * du],
            chol: vec![0.0; du * du],
            inv_diag: vec![0.0; du],
            chol_inv: vec![0.0; du * du],
            trace: keep_trace.then(|| BackwardTrace {
                cost_hessian: vec![0.0; horizon * d * d],
                cost_gradient: vec![0.0; horizon * d],
                q_hessian: vec![0.0; horizon * d * d],
                q_gradient: vec![0.0; horizon * d],
                value_hessian: vec![0.0; horizon * dx * dx],
                value_gradient: vec![0.0; horizon * dx],
            }),
            gain: vec![0.0; horizon * du * dx],
            bias: vec![0.0; horizon * du],
            covariance: vec![0.0; horizon * du * du],
        }
    }
}

/// Checks that the augmentation and the dynamics agree and that η is usable.
pub(crate) fn check_backward_inputs(
    dynamics: &LinearDynamics,
    augmentation: &dyn CostAugmentation,
    kl_multiplier: f64,
) -> Result<()> {
    let dyn_dims = (dynamics.horizon, dynamics.state_dim, dynamics.action_dim);
    if augmentation.dims() != dyn_dims {
        return Err(LfdError::shape(
            "augmented cost vs dynamics (T, dX, dU)",
            format!("{dyn_dims:?} (the dynamics)"),
            format!("{:?}", augmentation.dims()),
        ));
    }
    if !(kl_multiplier.is_finite() && kl_multiplier > 0.0) {
        return Err(LfdError::InvalidParameter {
            what: "eta (KL multiplier)".into(),
            reason: format!("must be positive and finite, got {kl_multiplier}"),
        });
    }
    Ok(())
}

/// One backward pass at KL multiplier `kl_multiplier` (module doc). `condition` only names
/// the training condition in the error.
pub fn backward_pass(
    dynamics: &LinearDynamics,
    augmentation: &dyn CostAugmentation,
    kl_multiplier: f64,
    condition: usize,
) -> Result<BackwardResult> {
    check_backward_inputs(dynamics, augmentation, kl_multiplier)?;
    let (t, dx, du) = augmentation.dims();
    let mut work = BackwardWorkspace::new(t, dx, du, false);
    backward_with(dynamics, augmentation, kl_multiplier, condition, &mut work)
}

/// [`backward_pass`] that also returns the local arrays of the successful sweep.
pub fn backward_pass_traced(
    dynamics: &LinearDynamics,
    augmentation: &dyn CostAugmentation,
    kl_multiplier: f64,
    condition: usize,
) -> Result<(BackwardResult, BackwardTrace)> {
    check_backward_inputs(dynamics, augmentation, kl_multiplier)?;
    let (t, dx, du) = augmentation.dims();
    let mut work = BackwardWorkspace::new(t, dx, du, true);
    let result = backward_with(dynamics, augmentation, kl_multiplier, condition, &mut work)?;
    let trace = work
        .trace
        .take()
        .expect("the workspace was made to keep a trace");
    Ok((result, trace))
}

/// The backward pass with retries, on a preallocated workspace (inputs already validated).
#[inline(always)] // compiled at the SIMD level of the dispatching caller
pub(crate) fn backward_with(
    dynamics: &LinearDynamics,
    augmentation: &dyn CostAugmentation,
    kl_multiplier: f64,
    condition: usize,
    work: &mut BackwardWorkspace,
) -> Result<BackwardResult> {
    let (horizon, dx, du) = work.dims;
    let eta_in = kl_multiplier;
    let mut eta = eta_in;
    let mut increment = ETA_INCREMENT_START;
    let mut etas_tried = Vec::new();
    loop {
        etas_tried.push(eta);
        match sweep(dynamics, augmentation, eta, work) {
            Ok(()) => break,
            Err(step) => {
                eta = eta_in + increment;
                increment *= 2.0;
                if eta >= ETA_LIMIT {
                    return Err(LfdError::EtaLimit {
                        condition,
                        step,
                        eta,
                        limit: ETA_LIMIT,
                    });
                }
            }
        }
    }
    let controller = LinearGaussianController::new_inlined(
        horizon,
        dx,
        du,
        work.gain.clone(),
        work.bias.clone(),
        work.covariance.clone(),
    )?;
    Ok(BackwardResult {
        controller,
        kl_multiplier: eta,
        etas_tried,
    })
}

/// One sweep t = T-1 … 0 at η; `Err(t)` names the first step whose Q_uu is not positive
/// definite. Each step is the three stages of the module doc: the Q-function
/// ([`q_function_at`]), the controller from it ([`controller_at`]) and the value function
/// passed to step t-1 ([`value_function_at`]).
#[inline(always)] // compiled at the SIMD level of the dispatching caller
fn sweep(
    dynamics: &LinearDynamics,
    augmentation: &dyn CostAugmentation,
    eta: f64,
    w: &mut BackwardWorkspace,
) -> std::result::Result<(), usize> {
    let horizon = w.dims.0;
    for t in (0..horizon).rev() {
        q_function_at(dynamics, augmentation, eta, t, w);
        controller_at(t, w)?;
        value_function_at(t, w);
    }
    Ok(())
}

/// Q_t = sym(C̃_t + m_t F_tᵀ V_{t+1} F_t) and q_t = c̃_t + m_t F_tᵀ (v_{t+1} + V_{t+1} f_t)
/// into `q_hessian` and `q_gradient` (Q_t = sym(C̃_t), q_t = c̃_t at the last step), and
/// into the trace with the augmented cost when one is kept.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
fn q_function_at(
    dynamics: &LinearDynamics,
    augmentation: &dyn CostAugmentation,
    eta: f64,
    t: usize,
    w: &mut BackwardWorkspace,
) {
    let (horizon, dx, du) = w.dims;
    let d = dx + du;
    let qtt = &mut w.q_hessian;
    let qt = &mut w.q_gradient;
    augmentation.augment_step(eta, t, qtt, qt);
    if let Some(trace) = w.trace.as_mut() {
        trace.cost_hessian[t * d * d..(t + 1) * d * d].copy_from_slice(qtt);
        trace.cost_gradient[t * d..(t + 1) * d].copy_from_slice(qt);
    }
    // Q = sym(C̃ + m FᵀVF) = sym(C̃) + m FᵀVF: FᵀVF is symmetric, so only its upper
    // triangle is computed, added to that of sym(C̃), and then mirrored.
    symmetrize_upper(qtt, d);
    if t + 1 < horizon {
        let mult = augmentation.value_multiplier(eta, t);
        let fm = dynamics.matrix_at(t);
        let f_mat = view(fm, dx, d);
        let next = value_slot(t + 1);
        let vxx = &w.value_hessian[next * dx * dx..(next + 1) * dx * dx];
        let vx = &w.value_gradient[next * dx..(next + 1) * dx];
        gemm(
            view_mut(&mut w.vf, dx, d),
            false,
            view(vxx, dx, dx),
            f_mat,
            1.0,
        );
        gemm_upper(
            view_mut(qtt, d, d),
            f_mat.transpose(),
            view(&w.vf, dx, d),
            mult,
        );
        w.vf_offset.copy_from_slice(vx);
        gemv(&mut w.vf_offset, true, vxx, dynamics.offset_at(t), 1.0);
        gemv_t(qt, true, fm, &w.vf_offset, mult);
    }
    mirror_upper(qtt, d);
    if let Some(trace) = w.trace.as_mut() {
        trace.q_hessian[t * d * d..(t + 1) * d * d].copy_from_slice(qtt);
        trace.q_gradient[t * d..(t + 1) * d].copy_from_slice(qt);
    }
}

/// The step-t controller from Q_t: Q_uu = RᵀR (upper Cholesky; `Err(t)` if Q_uu is not
/// positive definite), Σ_t = R⁻¹R⁻ᵀ = Q_uu⁻¹, k_t = -Q_uu⁻¹ q_u and K_t = -Q_uu⁻¹ Q_ux,
/// into `covariance`, `bias` and `gain`.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
fn controller_at(t: usize, w: &mut BackwardWorkspace) -> std::result::Result<(), usize> {
    let (_, dx, du) = w.dims;
    let d = dx + du;
    let (qtt, qt) = (&w.q_hessian, &w.q_gradient);
    for i in 0..du {
        w.quu[i * du..(i + 1) * du].copy_from_slice(&qtt[(dx + i) * d + dx..(dx + i + 1) * d]);
    }
    if cholesky_upper(&w.quu, du, &mut w.chol).is_err() {
        return Err(t);
    }
    let r = &w.chol;
    inverse_from_upper_cholesky(
        r,
        du,
        &mut w.chol_inv,
        &mut w.covariance[t * du * du..(t + 1) * du * du],
    );
    // k = -R⁻¹ R⁻ᵀ q_u and K = -R⁻¹ R⁻ᵀ Q_ux, column by column of the right-hand side.
    for (inv, i) in w.inv_diag.iter_mut().zip(0..du) {
        *inv = 1.0 / r[i * du + i];
    }
    let bias = &mut w.bias[t * du..(t + 1) * du];
    for i in 0..du {
        bias[i] = -qt[dx + i];
    }
    solve_upper_cholesky(r, &w.inv_diag, bias, 1);
    let gain = &mut w.gain[t * du * dx..(t + 1) * du * dx];
    for i in 0..du {
        for j in 0..dx {
            gain[i * dx + j] = -qtt[(dx + i) * d + j];
        }
    }
    solve_upper_cholesky(r, &w.inv_diag, gain, dx);
    Ok(())
}

/// The value function handed to step t-1: V_t = sym(Q_xx + Q_xu K_t) and
/// v_t = q_x + Q_xu k_t, into `value_hessian` and `value_gradient` at t.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
fn value_function_at(t: usize, w: &mut BackwardWorkspace) {
    let (_, dx, du) = w.dims;
    let d = dx + du;
    let (qtt, qt) = (&w.q_hessian, &w.q_gradient);
    let gain = &w.gain[t * du * dx..(t + 1) * du * dx];
    let bias = &w.bias[t * du..(t + 1) * du];
    let slot = value_slot(t);
    let vxx = &mut w.value_hessian[slot * dx * dx..(slot + 1) * dx * dx];
    let vx = &mut w.value_gradient[slot * dx..(slot + 1) * dx];
    for i in 0..dx {
        vxx[i * dx..(i + 1) * dx].copy_from_slice(&qtt[i * d..i * d + dx]);
    }
    let q_full = view(qtt, d, d);
    let v_mat = view_mut(vxx, dx, dx);
    let q_xu = q_full.submatrix(0, dx, dx, du);
    gemm(v_mat, true, q_xu, view(gain, du, dx), 1.0);
    for i in 0..dx {
        let qrow = &qtt[i * d..(i + 1) * d];
        vx[i] = qt[i]
            + qrow[dx..]
                .iter()
                .zip(bias.iter())
                .map(|(q, b)| q * b)
                .sum::<f64>();
    }
    symmetrize(vxx, dx);
    if let Some(trace) = w.trace.as_mut() {
        trace.value_hessian[t * dx * dx..(t + 1) * dx * dx].copy_from_slice(vxx);
        trace.value_gradient[t * dx..(t + 1) * dx].copy_from_slice(vx);
    }
}

/// The slot of step t's value function in the workspace's two: steps alternate, so that
/// step t writes the slot step t+1 did not.
#[inline(always)]
fn value_slot(t: usize) -> usize {
    t % 2
}

/// Solves (RᵀR) X = B in place for `cols` right-hand sides, B row-major `n x cols`, given
/// `inv_diag`, the n numbers 1 / R_ii: row operations b_i ← b_i - r · b_k on whole rows, so
/// that each vectorises across the right-hand sides, each row then scaled by 1 / R_ii.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
fn solve_upper_cholesky(r: &[f64], inv_diag: &[f64], b: &mut [f64], cols: usize) {
    let n = inv_diag.len();
    // Rᵀ Y = B (forward substitution, Rᵀ lower triangular).
    for i in 0..n {
        let (done, rest) = b.split_at_mut(i * cols);
        let row = &mut rest[..cols];
        for (k, row_k) in done.chunks_exact(cols).enumerate() {
            subtract_scaled(row, r[k * n + i], row_k);
        }
        scale(row, inv_diag[i]);
    }
    // R X = Y (back substitution).
    for i in (0..n).rev() {
        let (head, done) = b.split_at_mut((i + 1) * cols);
        let row = &mut head[i * cols..];
        for (k, row_k) in (i + 1..n).zip(done.chunks_exact(cols)) {
            subtract_scaled(row, r[i * n + k], row_k);
        }
        scale(row, inv_diag[i]);
    }
}

/// row ← row - a · other, element by element.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
fn subtract_scaled(row: &mut [f64], a: f64, other: &[f64]) {
    for (x, y) in row.iter_mut().zip(other) {
        *x -= a * y;
    }
}

/// row ← row · a.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
fn scale(row: &mut [f64], a: f64) {
    for x in row.iter_mut() {
        *x *= a;
    }
}
