//! Forward pass: the Gaussian state-action marginals p(x_t, u_t) of a linear-Gaussian
//! controller run through linear-Gaussian dynamics.
//!
//! With x_0 ~ N(m_0, S_0) and u_t = K_t x_t + k_t + e_t, e_t ~ N(0, Σ_t):
//!
//! ```text
//! μ_t = [m_t; K_t m_t + k_t]
//! Σ̂_t = [[S_t, S_t K_tᵀ], [K_t S_t, K_t S_t K_tᵀ + Σ_t]]
//! m_{t+1} = F_t μ_t + f_t,   S_{t+1} = F_t Σ̂_t F_tᵀ + W_t
//! ```
//!
//! (`TrajOptLQRPython.forward` of cbfinn/gps; F, f, W of the last step are never read.)

use crate::controller::LinearGaussianController;
use crate::dynamics_model::LinearDynamics;
use crate::error::{check_finite_len, LfdError, Result};
use crate::linalg::cholesky_upper;

use super::dense::{gemm, gemm_upper, gemv, view, view_mut};

/// Gaussian state-action marginals over horizon T: means [T, d] and covariances [T, d, d],
/// d = dX + dU, of y_t = [x_t; u_t].
#[derive(Debug, Clone, PartialEq)]
pub struct StateActionMarginals {
    pub horizon: usize,
    pub state_dim: usize,
    pub action_dim: usize,
    /// μ_t, [T, d] flat.
    pub mean: Vec<f64>,
    /// Σ̂_t, [T, d, d] flat.
    pub covariance: Vec<f64>,
}

impl StateActionMarginals {
    /// Marginals from flat arrays; checks sizes and finiteness (not positive definiteness:
    /// a deterministic start gives singular blocks).
    pub fn new(
        horizon: usize,
        state_dim: usize,
        action_dim: usize,
        mean: Vec<f64>,
        covariance: Vec<f64>,
    ) -> Result<Self> {
        let d = state_dim + action_dim;
        if horizon == 0 || state_dim == 0 || action_dim == 0 {
            return Err(LfdError::shape(
                "marginal dimensions",
                "positive T, dX, dU",
                format!("T={horizon}, dX={state_dim}, dU={action_dim}"),
            ));
        }
        check_finite_len("marginal mean", &mean, horizon * d)?;
        check_finite_len("marginal covariance", &covariance, horizon * d * d)?;
        Ok(StateActionMarginals {
            horizon,
            state_dim,
            action_dim,
            mean,
            covariance,
        })
    }

    /// d = dX + dU.
    pub fn dim(&self) -> usize {
        self.state_dim + self.action_dim
    }
    /// μ_t.
    pub fn mean_at(&self, t: usize) -> &[f64] {
        let d = self.dim();
        &self.mean[t * d..(t + 1) * d]
    }
    /// Σ̂_t, d x d row-major.
    pub fn covariance_at(&self, t: usize) -> &[f64] {
        let d = self.dim();
        &self.covariance[t * d * d..(t + 1) * d * d]
    }
}

/// Checks that the controller and the dynamics share T, dX and dU.
pub(crate) fn check_controller_dynamics(
    controller: &LinearGaussianController,
    dynamics: &LinearDynamics,
) -> Result<()> {
    let c = (
        controller.horizon(),
        controller.state_dim(),
        controller.action_dim(),
    );
    let m = (dynamics.horizon, dynamics.state_dim, dynamics.action_dim);
    if c != m {
        return Err(LfdError::shape(
            "controller vs dynamics (T, dX, dU)",
            format!("{m:?} (the dynamics)"),
            format!("{c:?}"),
        ));
    }
    Ok(())
}

/// Checks an initial-state distribution N(m_0, S_0): sizes, finiteness, symmetry and
/// positive semi-definiteness of S_0 (Cholesky of S_0 + 1e-12·(1+max|S_0|)·I).
pub(crate) fn check_initial_state(x0_mean: &[f64], x0_covariance: &[f64], dx: usize) -> Result<()> {
    check_finite_len("initial state mean x0mu", x0_mean, dx)?;
    check_finite_len("initial state covariance x0sigma", x0_covariance, dx * dx)?;
    let scale = x0_covariance.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut shifted = x0_covariance.to_vec();
    for i in 0..dx {
        for j in 0..i {
            let (a, b) = (x0_covariance[i * dx + j], x0_covariance[j * dx + i]);
            if (a - b).abs() > 1e-10 * (1.0 + a.abs().max(b.abs())) {
                return Err(LfdError::NotPositiveDefinite {
                    what: "initial state covariance x0sigma".into(),
                    at: format!(": not symmetric at ({i}, {j})"),
                });
            }
        }
        shifted[i * dx + i] += 1e-12 * (1.0 + scale);
    }
    let mut r = vec![0.0; dx * dx];
    cholesky_upper(&shifted, dx, &mut r).map_err(|_| LfdError::NotPositiveDefinite {
        what: "initial state covariance x0sigma".into(),
        at: " (not positive semi-definite)".into(),
    })
}

/// Buffers of the forward pass, allocated once and reused across calls (e.g. by the dual
/// gradient descent).
pub(crate) struct ForwardWorkspace {
    /// F_t Σ̂_t, dX x d.
    f_sigma: Vec<f64>,
}

impl ForwardWorkspace {
    pub(crate) fn new(dx: usize, du: usize) -> Self {
        ForwardWorkspace {
            f_sigma: vec![0.0; dx * (dx + du)],
        }
    }
}

/// The state-action marginals of `controller` under `dynamics` from x_0 ~ N(x0_mean,
/// x0_covariance) (see the module doc for the recursion).
pub fn forward_pass(
    controller: &LinearGaussianController,
    dynamics: &LinearDynamics,
    x0_mean: &[f64],
    x0_covariance: &[f64],
) -> Result<StateActionMarginals> {
    check_controller_dynamics(controller, dynamics)?;
    check_initial_state(x0_mean, x0_covariance, dynamics.state_dim)?;
    let (t, dx, du) = (dynamics.horizon, dynamics.state_dim, dynamics.action_dim);
    let d = dx + du;
    let mut marginals = StateActionMarginals {
        horizon: t,
        state_dim: dx,
        action_dim: du,
        mean: vec![0.0; t * d],
        covariance: vec![0.0; t * d * d],
    };
    let mut work = ForwardWorkspace::new(dx, du);
    forward_into(
        controller,
        dynamics,
        x0_mean,
        x0_covariance,
        &mut work,
        &mut marginals,
    );
    Ok(marginals)
}

/// The forward recursion into preallocated `out` (inputs already validated): m_0, S_0 into
/// step 0, then at each step the action blocks ([`action_marginal_at`]) and, before the
/// last step, the next state's ([`next_state_marginal_at`]).
#[inline(always)] // compiled at the SIMD level of the dispatching caller
pub(crate) fn forward_into(
    controller: &LinearGaussianController,
    dynamics: &LinearDynamics,
    x0_mean: &[f64],
    x0_covariance: &[f64],
    work: &mut ForwardWorkspace,
    out: &mut StateActionMarginals,
) {
    let (horizon, dx, du) = (dynamics.horizon, dynamics.state_dim, dynamics.action_dim);
    let d = dx + du;
    // S_0 and m_0 into the state blocks of step 0.
    {
        let sigma0 = &mut out.covariance[..d * d];
        for i in 0..dx {
            sigma0[i * d..i * d + dx].copy_from_slice(&x0_covariance[i * dx..(i + 1) * dx]);
        }
        out.mean[..dx].copy_from_slice(x0_mean);
    }
    for t in 0..horizon {
        action_marginal_at(controller, t, out);
        if t + 1 < horizon {
            next_state_marginal_at(dynamics, t, work, out);
        }
    }
}

/// The action blocks of step t from its state blocks m_t, S_t and the controller:
/// Σ̂_xu = S_t K_tᵀ, Σ̂_ux = K_t S_t = (S_t K_tᵀ)ᵀ, Σ̂_uu = K_t S_t K_tᵀ + Σ_t and
/// μ_u = K_t m_t + k_t.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
fn action_marginal_at(
    controller: &LinearGaussianController,
    t: usize,
    out: &mut StateActionMarginals,
) {
    let (dx, du) = (out.state_dim, out.action_dim);
    let d = dx + du;
    let gain = controller.gain(t);
    let sigma_t = &mut out.covariance[t * d * d..(t + 1) * d * d];
    {
        // S Kᵀ into the upper-right block (reads the state block, rows of stride d).
        let mut full = view_mut(sigma_t, d, d);
        let (top, bottom) = full.as_mut().split_at_row_mut(dx);
        let (sxx, mut sxu) = top.split_at_col_mut(dx);
        let k_mat = view(gain, du, dx);
        gemm(sxu.as_mut(), false, sxx.as_ref(), k_mat.transpose(), 1.0);
        // K S = (S Kᵀ)ᵀ into the lower-left block; K (S Kᵀ) + Σ into the action block.
        let (_, mut suu) = bottom.split_at_col_mut(dx);
        gemm(suu.as_mut(), false, k_mat, sxu.as_ref(), 1.0);
    }
    let cov = controller.covariance(t);
    for i in 0..du {
        for j in 0..dx {
            sigma_t[(dx + i) * d + j] = sigma_t[j * d + dx + i];
        }
        for j in 0..du {
            sigma_t[(dx + i) * d + dx + j] += cov[i * du + j];
        }
    }
    let mu_t = &mut out.mean[t * d..(t + 1) * d];
    let (mx, mu_u) = mu_t.split_at_mut(dx);
    mu_u.copy_from_slice(controller.bias(t));
    gemv(mu_u, true, gain, mx, 1.0);
}

/// The state blocks of step t+1 through the dynamics: S_{t+1} = F_t Σ̂_t F_tᵀ + W_t and
/// m_{t+1} = F_t μ_t + f_t.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
fn next_state_marginal_at(
    dynamics: &LinearDynamics,
    t: usize,
    work: &mut ForwardWorkspace,
    out: &mut StateActionMarginals,
) {
    let (dx, du) = (out.state_dim, out.action_dim);
    let d = dx + du;
    let fm = dynamics.matrix_at(t);
    let (head, tail) = out.covariance.split_at_mut((t + 1) * d * d);
    let sigma_t = &head[t * d * d..];
    let next = &mut tail[..d * d];
    let f_mat = view(fm, dx, d);
    gemm(
        view_mut(&mut work.f_sigma, dx, d),
        false,
        f_mat,
        view(sigma_t, d, d),
        1.0,
    );
    let w = dynamics.covariance_at(t);
    // S_{t+1} = W + (F Σ̂) Fᵀ, symmetric: the upper triangle, then mirrored.
    for i in 0..dx {
        next[i * d..i * d + dx].copy_from_slice(&w[i * dx..(i + 1) * dx]);
    }
    let mut next_full = view_mut(next, d, d);
    let (top, _) = next_full.as_mut().split_at_row_mut(dx);
    let (sxx, _) = top.split_at_col_mut(dx);
    gemm_upper(sxx, view(&work.f_sigma, dx, d), f_mat.transpose(), 1.0);
    for i in 0..dx {
        for j in i + 1..dx {
            next[j * d + i] = next[i * d + j];
        }
    }
    let (mhead, mtail) = out.mean.split_at_mut((t + 1) * d);
    let mu_t = &mhead[t * d..];
    let mx_next = &mut mtail[..dx];
    mx_next.copy_from_slice(dynamics.offset_at(t));
    gemv(mx_next, true, fm, mu_t, 1.0);
}
