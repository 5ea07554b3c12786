//! Per-step dynamics fitting (docs/design.md 4.3): for each t < T-1, the N tuples
//! y_n = [x_t, u_t, x_{t+1}] of one condition's samples, with weights 1/N, give
//! x_{t+1} ~ N(F_t [x_t; u_t] + f_t, Σ_t) by the joint Gaussian fit of
//! [`crate::joint_gaussian_fit`], conditioned on the (x, u) block:
//!
//! - with the GMM prior (the reference's `DynamicsLRPrior.fit`): the NIW prior from the
//!   mixture evaluated at the N tuples, and `regularization` added to every entry of the
//!   (x, u) block;
//! - without a prior: ridge least squares, the same conditional of the empirical Gaussian
//!   (Φ = 0, m = n₀ = 0) with `ridge` on the diagonal of the (x, u) block, i.e.
//!   F_t = (Ŝ_xx + ridge I)⁻¹ Ŝ_x,x' transposed, f_t = μ̂' - F_t μ̂.
//!
//! The last step is left at zero, as in the reference.

mod gmm_prior;

pub use gmm_prior::{DynamicsPriorGmm, GmmPriorConfig};

use gmm_prior::transition_points;

use faer::traits::pulp::Arch;

use crate::dynamics_model::LinearDynamics;
use crate::error::{check_finite, LfdError, Result};
use crate::gmm::{Gmm, MixturePriorPlan};
use crate::joint_gaussian_fit::{JointFitWorkspace, Regulariser};
use crate::kernels::dispatch;
use crate::trajectory_batch::TrajectoryBatch;

/// The dynamics fit with the GMM prior (module doc). Needs N >= 2 trajectories and a fitted
/// prior of matching dimension.
pub fn fit_dynamics_with_prior(
    batch: &TrajectoryBatch,
    prior: &DynamicsPriorGmm,
    regularization: f64,
) -> Result<LinearDynamics> {
    let gmm = prior.fitted()?;
    let dim = 2 * batch.state_dim() + batch.action_dim();
    if gmm.dim() != dim {
        return Err(LfdError::shape(
            "dynamics prior dimension",
            format!("2dX+dU = {dim}"),
            gmm.dim(),
        ));
    }
    fit_per_step(
        batch,
        Regulariser::ConditioningBlockAllEntries(regularization),
        Some((gmm, prior.config().strength)),
    )
}

/// The dynamics fit without a prior: ridge least squares (module doc).
pub fn fit_dynamics_least_squares(batch: &TrajectoryBatch, ridge: f64) -> Result<LinearDynamics> {
    fit_per_step(batch, Regulariser::ConditioningBlockDiagonal(ridge), None)
}

/// The per-step loop shared by both fits; `prior` (the mixture and the strength s) gives
/// the NIW prior of step t, evaluated at its N points (without one, the fit has no prior).
/// The mixture's E-step runs once, on the tuples of all steps ([`MixturePriorPlan`]). All
/// buffers are allocated here.
///
/// The loop runs inside a SIMD dispatch, so that its kernels (inlined into it) are compiled
/// for the widest vector instructions the CPU has (AVX2 where present). LLVM neither fuses
/// nor reorders the floating-point operations, so the results equal the scalar build's.
fn fit_per_step(
    batch: &TrajectoryBatch,
    regulariser: Regulariser<'_>,
    prior: Option<(&Gmm, f64)>,
) -> Result<LinearDynamics> {
    dispatch(
        Arch::new(),
        #[inline(always)]
        || fit_per_step_kernel(batch, regulariser, prior),
    )
}

/// [`fit_per_step`] at the SIMD level of its caller.
#[inline(always)]
fn fit_per_step_kernel(
    batch: &TrajectoryBatch,
    regulariser: Regulariser<'_>,
    prior: Option<(&Gmm, f64)>,
) -> Result<LinearDynamics> {
    let (n, t_len, dx, du) = (
        batch.count(),
        batch.horizon(),
        batch.state_dim(),
        batch.action_dim(),
    );
    if n < 2 {
        return Err(LfdError::shape(
            "trajectories for the dynamics fit",
            ">= 2",
            n,
        ));
    }
    if let Regulariser::ConditioningBlockAllEntries(r) | Regulariser::ConditioningBlockDiagonal(r) =
        regulariser
    {
        check_finite("dynamics regularization", &[r])?;
    }
    let d1 = dx + du;
    let dim = d1 + dx;
    let mut matrix = vec![0.0; t_len * dx * d1];
    let mut offset = vec![0.0; t_len * dx];
    let mut covariance = vec![0.0; t_len * dx * dx];
    let weights = vec![1.0 / n as f64; n];
    let all_points = transition_points(batch);
    let mut plan: Option<MixturePriorPlan<'_>> =
        prior.map(|(gmm, strength)| gmm.prior_plan(&all_points, strength));
    let mut points = vec![0.0; n * dim];
    let mut mu0 = vec![0.0; dim];
    let (mut m, mut n0) = (0.0, 0.0);
    let mut ws = JointFitWorkspace::new(dim, d1, n);
    for t in 0..t_len - 1 {
        let rows = (0..n).map(|i| i * (t_len - 1) + t);
        for (i, r) in rows.clone().enumerate() {
            points[i * dim..(i + 1) * dim].copy_from_slice(&all_points[r * dim..(r + 1) * dim]);
        }
        match plan.as_mut() {
            Some(plan) => (m, n0) = plan.eval_into(rows, &mut mu0, ws.prior_scatter_mut()),
            None => ws.prior_scatter_mut().fill(0.0),
        }
        ws.fit(
            &points,
            &weights,
            &mu0,
            m,
            n0,
            regulariser,
            &mut matrix[t * dx * d1..(t + 1) * dx * d1],
            &mut offset[t * dx..(t + 1) * dx],
            &mut covariance[t * dx * dx..(t + 1) * dx * dx],
        )
        .map_err(|_| LfdError::NotPositiveDefinite {
            what: "(x, u) block of the dynamics posterior covariance".into(),
            at: format!(" at time step {t}"),
        })?;
    }
    LinearDynamics::new(t_len, dx, du, matrix, offset, covariance)
}
