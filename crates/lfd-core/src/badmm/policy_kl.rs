//! Sample estimate of the KL between a controller and the policy at the sample states
//! (`AlgorithmBADMM._policy_kl`, its first output), which drives the ν update.
//!
//! With the policy's state-independent covariance Σ^π_t (precision P^π_t), its means
//! π_i,t at the sample states x_i,t and the controller's u_i,t = K_t x_i,t + k_t, Σ_t:
//!
//! ```text
//! kl_t = ½ tr(P^π Σ_t) - ½ dU - ½ ln|Σ_t| + ½ ln|Σ^π_t| + ½ mean_i (π_i,t - u_i,t)ᵀ P^π (π_i,t - u_i,t)
//! ```
//!
//! i.e. the mean over samples of KL(controller(u|x_i) ‖ policy(u|x_i)).

use crate::controller::LinearGaussianController;
use crate::error::{check_finite_len, LfdError, Result};
use crate::linalg::{cholesky_upper, inverse_from_upper_cholesky};
use crate::lqg::kl::log_det_from_upper_cholesky;

/// kl_t per step (module doc). `states` [N, T, dX], `policy_means` [N, T, dU],
/// `policy_covariance` [T, dU, dU] (symmetric positive definite).
pub fn sample_policy_kl(
    controller: &LinearGaussianController,
    n_samples: usize,
    states: &[f64],
    policy_means: &[f64],
    policy_covariance: &[f64],
) -> Result<Vec<f64>> {
    let (horizon, dx, du) = (
        controller.horizon(),
        controller.state_dim(),
        controller.action_dim(),
    );
    if n_samples == 0 {
        return Err(LfdError::shape("policy KL samples", "N >= 1", 0));
    }
    check_finite_len("sample states", states, n_samples * horizon * dx)?;
    check_finite_len("policy means", policy_means, n_samples * horizon * du)?;
    check_finite_len("policy covariance", policy_covariance, horizon * du * du)?;
    let (mut chol, mut work, mut prec) =
        (vec![0.0; du * du], vec![0.0; du * du], vec![0.0; du * du]);
    let mut diff = vec![0.0; du];
    let mut kl = vec![0.0; horizon];
    for t in 0..horizon {
        let cov_pi = &policy_covariance[t * du * du..(t + 1) * du * du];
        cholesky_upper(cov_pi, du, &mut chol).map_err(|_| LfdError::NotPositiveDefinite {
            what: "policy covariance".into(),
            at: format!(" at time step {t}"),
        })?;
        inverse_from_upper_cholesky(&chol, du, &mut work, &mut prec);
        let log_det_pi = log_det_from_upper_cholesky(&chol, du);
        let log_det_c = log_det_from_upper_cholesky(controller.chol_covariance(t), du);
        let cov_c = controller.covariance(t);
        let trace: f64 = prec.iter().zip(cov_c).map(|(p, c)| p * c).sum();
        let (gain, bias) = (controller.gain(t), controller.bias(t));
        let mut mahalanobis = 0.0;
        for i in 0..n_samples {
            let x = &states[(i * horizon + t) * dx..(i * horizon + t + 1) * dx];
            let pi = &policy_means[(i * horizon + t) * du..(i * horizon + t + 1) * du];
            for a in 0..du {
                let u = bias[a]
                    + gain[a * dx..(a + 1) * dx]
                        .iter()
                        .zip(x)
                        .map(|(g, xv)| g * xv)
                        .sum::<f64>();
                diff[a] = pi[a] - u;
            }
            for a in 0..du {
                for b in 0..du {
                    mahalanobis += diff[a] * prec[a * du + b] * diff[b];
                }
            }
        }
        mahalanobis /= n_samples as f64;
        kl[t] =
            0.5 * trace - 0.5 * du as f64 - 0.5 * log_det_c + 0.5 * log_det_pi + 0.5 * mahalanobis;
    }
    Ok(kl)
}
