//! The policy step and the policy's local linearisation (docs/design.md 4.5, 4.6, 4.8): under
//! BADMM the global policy is fitted to every controller's actions shifted by the Lagrange
//! multipliers, then linearised around each condition's samples for the dual step and the
//! next trajectory update; under MDGPS (its S-step) it is fitted to the new controllers'
//! mean actions, and linearised for the next C-step.

use lfd_core::gmm::GmmInit;
use lfd_core::policy_linearisation::fit_policy_linearisation;
use lfd_core::trajectory_batch::TrajectoryBatch;
use lfd_core::{LinearGaussianController, Sample};
use rayon::prelude::*;

use crate::condition::ConditionState;
use crate::dynamics::ConditionModel;
use crate::error::{numerics, GpsError};
use crate::learner::{FitSettings, GlobalPolicy, PolicyLearner, RegressionBatch};
use crate::seeds::{derive, Stream};
use crate::settings::PolicyFitSettings;

/// The policy around one condition's samples.
pub struct PolicyAround {
    /// π's local linear-Gaussian fit with the condition's policy prior.
    pub linearisation: LinearGaussianController,
    /// μ_θ at every sample state, [N, T, dU].
    pub means: Vec<f64>,
}

/// The regression data of BADMM's policy step from every condition's controller samples and
/// policy rollouts: targets u = K x + k - Σ λ(x) / ν_t (the controller's mean shifted by the
/// multipliers, λ(x) = λ_K x + λ_k), precision Σ⁻¹ of the controller, weight ν_t.
pub fn policy_regression(
    conditions: &[ConditionState],
    controllers: &[LinearGaussianController],
    samples: &[&[Sample]],
    policy_samples: &[&[Sample]],
) -> RegressionBatch {
    let mut batch = RegressionBatch::new();
    for (c, (cond, controller)) in conditions.iter().zip(controllers).enumerate() {
        let (dx, du) = (controller.state_dim(), controller.action_dim());
        let mut u = vec![0.0; du];
        for s in samples[c].iter().chain(policy_samples[c]) {
            for t in 0..s.horizon() {
                let x = s.state(t);
                controller.mean_action(t, x, &mut u);
                let weight = cond.duals.policy_weight[t];
                let lk = cond.duals.lambda_gain_at(t);
                let lb = cond.duals.lambda_bias_at(t);
                let lambda: Vec<f64> = (0..du)
                    .map(|a| lb[a] + (0..dx).map(|j| lk[a * dx + j] * x[j]).sum::<f64>())
                    .collect();
                let cov = controller.covariance(t);
                for a in 0..du {
                    let shift: f64 = (0..du).map(|b| cov[a * du + b] * lambda[b]).sum();
                    batch.targets.push(u[a] - shift / weight.max(1e-12));
                }
                batch.states.extend_from_slice(x);
                batch.precisions.extend_from_slice(controller.precision(t));
                batch.weights.push(weight);
            }
        }
    }
    batch
}

/// The regression data of MDGPS's S-step (the reference's `AlgorithmMDGPS._update_policy`):
/// every row (x, t) of every condition's samples, target the new controller's mean
/// u = K_t x + k_t, precision Σ_t⁻¹ of that controller, weight ν_t (its initial value under
/// MDGPS, which never steps it). It minimises Σ_n w_n (μ_θ(x_n) - u_n)ᵀ Σ⁻¹ (μ_θ(x_n) - u_n),
/// the sample estimate of Σ_t E_p[KL(p(u|x) ‖ π_θ(u|x))] up to terms without θ: the
/// projection of the C-step's controllers onto the policy class.
pub fn supervised_regression(
    conditions: &[ConditionState],
    controllers: &[LinearGaussianController],
    samples: &[&[Sample]],
) -> RegressionBatch {
    let mut batch = RegressionBatch::new();
    for (c, (cond, controller)) in conditions.iter().zip(controllers).enumerate() {
        let mut u = vec![0.0; controller.action_dim()];
        for s in samples[c] {
            for t in 0..s.horizon() {
                let x = s.state(t);
                controller.mean_action(t, x, &mut u);
                batch.targets.extend_from_slice(&u);
                batch.states.extend_from_slice(x);
                batch.precisions.extend_from_slice(controller.precision(t));
                batch.weights.push(cond.duals.policy_weight[t]);
            }
        }
    }
    batch
}

/// The policy step: fixes the learner's normalisation at its first update, then fits it to
/// `batch` with the minibatch order seeded by (run seed, outer, inner iteration). Returns the
/// loss.
pub fn policy_update<L: PolicyLearner>(
    learner: &mut L,
    batch: &RegressionBatch,
    settings: &PolicyFitSettings,
    run_seed: u64,
    iteration: usize,
    inner_iteration: usize,
) -> Result<f64, L::Error> {
    if !learner.is_normalised() {
        learner.fit_normalisation(batch);
    }
    let (k, i) = (iteration as u64, inner_iteration as u64);
    learner.fit(
        batch,
        &FitSettings {
            epochs: settings.epochs,
            batch_size: settings.batch_size,
            learning_rate: settings.learning_rate,
            weight_decay: settings.weight_decay,
            shuffle_seed: derive(run_seed, Stream::PolicyShuffle, k, i, 0),
            early_stopping: settings.early_stopping,
        },
    )
}

/// The policy's diagonal covariance tiled over T, [T, dU, dU].
pub fn policy_covariance<P: GlobalPolicy>(policy: &P, horizon: usize) -> Vec<f64> {
    let var = policy.action_variance();
    let du = var.len();
    let mut cov = vec![0.0; horizon * du * du];
    for t in 0..horizon {
        for a in 0..du {
            cov[t * du * du + a * du + a] = var[a];
        }
    }
    cov
}

/// The policy's mean actions at every sample state of one condition, [N, T, dU].
pub(crate) fn policy_means<P: GlobalPolicy>(policy: &P, samples: &[Sample]) -> Vec<f64> {
    let du = policy.action_dim();
    let mut out = Vec::with_capacity(samples.len() * samples[0].horizon() * du);
    let mut u = vec![0.0; du];
    for s in samples {
        for t in 0..s.horizon() {
            policy.mean_action(s.state(t), &mut u);
            out.extend_from_slice(&u);
        }
    }
    out
}

/// Linearises the policy around every condition's samples: updates its policy prior with
/// the samples' (x, μ_θ(x)) (seeded by run seed, outer and inner iteration, index) and fits
/// the linear-Gaussian policy with covariance `policy_covariance`. Each condition uses only
/// its own samples, prior and seed, so the conditions run in parallel and the result does
/// not depend on the thread count.
pub fn linearise_policy<E, L>(
    conditions: &mut [ConditionState],
    learner: &L,
    models: &[ConditionModel],
    samples: &[&[Sample]],
    policy_covariance: &[f64],
    (run_seed, iteration, inner_iteration): (u64, usize, usize),
) -> Result<Vec<PolicyAround>, GpsError<E, L::Error>>
where
    E: std::error::Error + Send + 'static,
    L: PolicyLearner,
{
    let policy = learner.policy();
    let (k, i) = (iteration as u64, inner_iteration as u64);
    conditions
        .par_iter_mut()
        .zip(models.par_iter().zip(samples.par_iter()))
        .map(|(cond, (model, &cond_samples))| {
            let batch = &model.batch;
            let means = policy_means(policy, cond_samples);
            let prior_seed = derive(run_seed, Stream::PolicyPrior, k, i, cond.condition as u64);
            let act = |x: &[f64], u: &mut [f64]| {
                policy.mean_action(x, u);
                Ok(())
            };
            cond.policy_prior
                .update(batch, act, GmmInit::Seeded(prior_seed))
                .map_err(numerics(format!("policy prior of condition {}", cond.name)))?;
            let (n, horizon, dx) = (cond_samples.len(), batch.horizon(), batch.state_dim());
            let states = batch.states().to_vec();
            let policy_batch =
                TrajectoryBatch::new(n, horizon, dx, policy.action_dim(), states, means.clone())
                    .map_err(numerics("policy batch"))?;
            let linearisation =
                fit_policy_linearisation(&policy_batch, policy_covariance, &cond.policy_prior)
                    .map_err(numerics(format!(
                        "policy linearisation of condition {}",
                        cond.name
                    )))?;
            Ok(PolicyAround {
                linearisation,
                means,
            })
        })
        .collect()
}
