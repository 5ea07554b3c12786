//! The local linearisation of the neural-network policy around one condition's samples
//! (the reference's `PolicyPriorGMM` and `AlgorithmBADMM._update_policy_fit`): at each step
//! t the N points [x_t, μ_θ(x_t)] (weights 1/N) are fitted by the joint Gaussian fit of
//! [`crate::joint_gaussian_fit`] under the NIW prior of a GMM over [x, u] points, giving
//!
//! ```text
//! π(u | x_t) ≈ N(K_π,t x + k_π,t, S_π,t),   S_π,t = Σ_u|x + Σ̄_π,t,
//! ```
//!
//! with Σ̄_π,t the policy's own covariance (averaged over samples by the caller) and 10⁻⁸ I
//! added to the x block of the posterior at t = 0 only. The prior's mixture is fitted to
//! all T steps of the last `max_samples` trajectories, re-evaluating the current policy at
//! their states; K = max(2, min(max_clusters, ⌊N T / min_samples_per_cluster⌋)).

use faer::traits::pulp::Arch;

use crate::controller::LinearGaussianController;
use crate::dynamics_fit::GmmPriorConfig;
use crate::error::{check_finite_len, LfdError, Result};
use crate::gmm::{Gmm, GmmInit};
use crate::joint_gaussian_fit::{JointFitWorkspace, NiwPrior, Regulariser};
use crate::kernels::dispatch;
use crate::trajectory_batch::TrajectoryBatch;

/// The regulariser on the x block of the posterior at t = 0.
const FIRST_STEP_STATE_REGULARISER: f64 = 1e-8;

/// The GMM prior over [x, u] points of the policy (module doc).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PolicyPriorGmm {
    config: GmmPriorConfig,
    history: Option<TrajectoryBatch>,
    gmm: Option<Gmm>,
}

impl PolicyPriorGmm {
    /// An empty prior.
    pub fn new(config: GmmPriorConfig) -> Result<PolicyPriorGmm> {
        config.validate()?;
        Ok(PolicyPriorGmm {
            config,
            history: None,
            gmm: None,
        })
    }

    /// Adds the trajectories of `new_states` (their actions are not read) to the history,
    /// keeps the last `max_samples`, sets every stored action to the policy's mean action
    /// `mean_action(x, u_out)` at the stored state and refits the mixture (warm start when
    /// K is unchanged, else EM from `init`).
    pub fn update(
        &mut self,
        new_states: &TrajectoryBatch,
        mut mean_action: impl FnMut(&[f64], &mut [f64]) -> Result<()>,
        init: GmmInit<'_>,
    ) -> Result<()> {
        let keep = self.config.max_samples;
        let history = match &self.history {
            None => new_states.last(keep),
            Some(h) => h.appended_bounded(new_states, keep)?,
        };
        let (n, t_len, dx, du) = (
            history.count(),
            history.horizon(),
            history.state_dim(),
            history.action_dim(),
        );
        let dim = dx + du;
        let mut points = vec![0.0; n * t_len * dim];
        let mut actions = vec![0.0; n * t_len * du];
        for i in 0..n {
            for t in 0..t_len {
                let row = &mut points[(i * t_len + t) * dim..(i * t_len + t + 1) * dim];
                row[..dx].copy_from_slice(history.state(i, t));
                mean_action(history.state(i, t), &mut row[dx..])?;
                actions[(i * t_len + t) * du..(i * t_len + t + 1) * du].copy_from_slice(&row[dx..]);
            }
        }
        let history = TrajectoryBatch::new(n, t_len, dx, du, history.states().to_vec(), actions)?;
        let clusters = self.config.cluster_count(n * t_len);
        Gmm::fit_or_update(
            &mut self.gmm,
            &points,
            dim,
            clusters,
            init,
            self.config.max_iterations,
        )?;
        self.history = Some(history);
        Ok(())
    }

    /// The fitted mixture, once [`PolicyPriorGmm::update`] ran.
    pub fn gmm(&self) -> Option<&Gmm> {
        self.gmm.as_ref()
    }

    /// The NIW prior for query points [M, dX+dU].
    pub fn eval(&self, points: &[f64]) -> Result<NiwPrior> {
        self.fitted()?.niw_prior(points, self.config.strength)
    }

    fn fitted(&self) -> Result<&Gmm> {
        self.gmm.as_ref().ok_or_else(|| LfdError::InvalidParameter {
            what: "policy prior".into(),
            reason: "not fitted yet: call update first".into(),
        })
    }
}

/// The linearisation of the module doc: `batch` holds the samples' states and the policy's
/// mean actions at them, `policy_covariance` is Σ̄_π [T, dU, dU]. Needs N >= 2.
pub fn fit_policy_linearisation(
    batch: &TrajectoryBatch,
    policy_covariance: &[f64],
    prior: &PolicyPriorGmm,
) -> Result<LinearGaussianController> {
    let (n, t_len, dx, du) = (
        batch.count(),
        batch.horizon(),
        batch.state_dim(),
        batch.action_dim(),
    );
    if n < 2 {
        return Err(LfdError::shape(
            "samples for the policy linearisation",
            ">= 2",
            n,
        ));
    }
    check_finite_len("policy covariance", policy_covariance, t_len * du * du)?;
    let gmm = prior.fitted()?;
    let dim = dx + du;
    if gmm.dim() != dim {
        return Err(LfdError::shape(
            "policy prior dimension",
            format!("dX+dU = {dim}"),
            gmm.dim(),
        ));
    }
    let mut gain = vec![0.0; t_len * du * dx];
    let mut bias = vec![0.0; t_len * du];
    let mut covariance = vec![0.0; t_len * du * du];
    // The per-step fits run inside a SIMD dispatch (AVX2 where present), as the dynamics
    // fit's do.
    dispatch(
        Arch::new(),
        #[inline(always)]
        || {
            per_step_fits(
                batch,
                policy_covariance,
                gmm,
                prior.config.strength,
                &mut gain,
                &mut bias,
                &mut covariance,
            )
        },
    )?;
    LinearGaussianController::new(t_len, dx, du, gain, bias, covariance)
}

/// The per-step fits of [`fit_policy_linearisation`] on checked inputs, with the prior's
/// mixture and strength s, into K_π, k_π and S_π.
#[inline(always)] // so that it is compiled for the caller's SIMD level
fn per_step_fits(
    batch: &TrajectoryBatch,
    policy_covariance: &[f64],
    gmm: &Gmm,
    strength: f64,
    gain: &mut [f64],
    bias: &mut [f64],
    covariance: &mut [f64],
) -> Result<()> {
    let (n, t_len, dx, du) = (
        batch.count(),
        batch.horizon(),
        batch.state_dim(),
        batch.action_dim(),
    );
    let dim = dx + du;
    let weights = vec![1.0 / n as f64; n];
    // The points [x_t, u_t] of every step, row tN + i, for one E-step over all of them.
    let mut all_points = vec![0.0; t_len * n * dim];
    for (r, row) in all_points.chunks_exact_mut(dim).enumerate() {
        let (t, i) = (r / n, r % n);
        row[..dx].copy_from_slice(batch.state(i, t));
        row[dx..].copy_from_slice(batch.action(i, t));
    }
    let mut plan = gmm.prior_plan(&all_points, strength);
    let mut mu0 = vec![0.0; dim];
    let mut ws = JointFitWorkspace::new(dim, dx, n);
    for t in 0..t_len {
        let (m, n0) = plan.eval_into(t * n..(t + 1) * n, &mut mu0, ws.prior_scatter_mut());
        let regulariser = if t == 0 {
            Regulariser::ConditioningBlockDiagonal(FIRST_STEP_STATE_REGULARISER)
        } else {
            Regulariser::ConditioningBlockDiagonal(0.0)
        };
        let cov = &mut covariance[t * du * du..(t + 1) * du * du];
        ws.fit(
            &all_points[t * n * dim..(t + 1) * n * dim],
            &weights,
            &mu0,
            m,
            n0,
            regulariser,
            &mut gain[t * du * dx..(t + 1) * du * dx],
            &mut bias[t * du..(t + 1) * du],
            cov,
        )
        .map_err(|_| LfdError::NotPositiveDefinite {
            what: "state block of the policy posterior covariance".into(),
            at: format!(" at time step {t}"),
        })?;
        for (c, &p) in cov.iter_mut().zip(&policy_covariance[t * du * du..]) {
            *c += p;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::joint_gaussian_fit::gauss_fit_joint_prior;

    /// The mean action of a smooth nonlinear stand-in policy.
    fn policy(x: &[f64], u: &mut [f64]) {
        u[0] = 0.5 * x[0] - x[1] + (2.0 * x[2]).sin();
        u[1] = x[0] * x[1] - 0.3 * x[2];
    }

    #[test]
    fn linearisation_equals_the_joint_fit_of_each_step_under_its_prior() {
        let (n, t_len, dx, du) = (6, 4, 3, 2);
        let states: Vec<f64> = (0..n * t_len * dx)
            .map(|i| (i as f64 * 0.731).sin() + 0.1 * (i % 5) as f64)
            .collect();
        let mut actions = vec![0.0; n * t_len * du];
        for (x, u) in states.chunks_exact(dx).zip(actions.chunks_exact_mut(du)) {
            policy(x, u);
        }
        let batch = TrajectoryBatch::new(n, t_len, dx, du, states, actions).unwrap();
        let config = GmmPriorConfig {
            min_samples_per_cluster: 4,
            max_clusters: 3,
            ..GmmPriorConfig::default()
        };
        let mut prior = PolicyPriorGmm::new(config).unwrap();
        prior
            .update(
                &batch,
                |x, u| {
                    policy(x, u);
                    Ok(())
                },
                GmmInit::Seeded(7),
            )
            .unwrap();
        let policy_covariance: Vec<f64> = (0..t_len)
            .flat_map(|t| [0.1 + 0.01 * t as f64, 0.02, 0.02, 0.2])
            .collect();
        let fitted = fit_policy_linearisation(&batch, &policy_covariance, &prior).unwrap();
        let dim = dx + du;
        for t in 0..t_len {
            let mut points = Vec::new();
            for i in 0..n {
                points.extend_from_slice(batch.state(i, t));
                points.extend_from_slice(batch.action(i, t));
            }
            let niw = prior.eval(&points).unwrap();
            let regulariser = if t == 0 {
                FIRST_STEP_STATE_REGULARISER
            } else {
                0.0
            };
            let step = gauss_fit_joint_prior(
                &points,
                &vec![1.0 / n as f64; n],
                &niw,
                dx,
                Regulariser::ConditioningBlockDiagonal(regulariser),
            )
            .unwrap();
            let close = |a: &[f64], b: &[f64]| {
                let scale = b.iter().fold(1e-12_f64, |m, v| m.max(v.abs()));
                a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-9 * scale)
            };
            assert!(close(fitted.gain(t), &step.gain), "gain at t = {t}");
            assert!(close(fitted.bias(t), &step.bias), "bias at t = {t}");
            let expected: Vec<f64> = step
                .covariance
                .iter()
                .zip(&policy_covariance[t * du * du..(t + 1) * du * du])
                .map(|(c, p)| c + p)
                .collect();
            assert!(
                close(fitted.covariance(t), &expected),
                "covariance at t = {t}"
            );
            assert_eq!(dim, niw.dim());
        }
    }
}
