//! Algorithm 1, step 2: time-varying linear-Gaussian dynamics p(x_t+1 | x_t, u_t) of every
//! condition, fitted to its samples with the normal-inverse-Wishart prior of a Gaussian
//! mixture over (x, u, x') tuples (docs/design.md 4.3), and the initial-state Gaussian.

use lfd_core::dynamics_fit::fit_dynamics_with_prior;
use lfd_core::gmm::GmmInit;
use lfd_core::trajectory_batch::TrajectoryBatch;
use lfd_core::{LinearDynamics, Sample};
use rayon::prelude::*;

use crate::condition::ConditionState;
use crate::error::{numerics, GpsError};
use crate::seeds::{derive, Stream};

/// Floor of the initial-state variance per coordinate, as in the public GPS code.
const INITIAL_VARIANCE_FLOOR: f64 = 1e-6;

/// What one condition's samples say about its dynamics.
pub struct ConditionModel {
    /// The samples as one batch [N, T, ·].
    pub batch: TrajectoryBatch,
    pub dynamics: LinearDynamics,
    /// x_0 ~ N(initial_mean, initial_covariance).
    pub initial_mean: Vec<f64>,
    pub initial_covariance: Vec<f64>,
}

/// x_0 ~ N(mean, diag(max(var, floor))) of a condition's samples.
fn initial_state(samples: &[Sample]) -> (Vec<f64>, Vec<f64>) {
    let dx = samples[0].state_dim();
    let n = samples.len() as f64;
    let mut mean = vec![0.0; dx];
    for s in samples {
        for (m, v) in mean.iter_mut().zip(s.state(0)) {
            *m += v / n;
        }
    }
    let mut cov = vec![0.0; dx * dx];
    for i in 0..dx {
        let var: f64 = samples
            .iter()
            .map(|s| (s.state(0)[i] - mean[i]).powi(2) / n)
            .sum();
        cov[i * dx + i] = var.max(INITIAL_VARIANCE_FLOOR);
    }
    (mean, cov)
}

/// Updates each condition's dynamics prior with its samples `samples[c]` and fits its
/// dynamics with ridge `regularization`. Each condition's prior and fit use only its own
/// samples; the conditions run in parallel, each with its own seed (run seed, iteration,
/// index), so the result does not depend on the thread count.
pub fn fit_dynamics<E, L>(
    conditions: &mut [ConditionState],
    samples: &[&[Sample]],
    run_seed: u64,
    iteration: usize,
    regularization: f64,
) -> Result<Vec<ConditionModel>, GpsError<E, L>>
where
    E: std::error::Error + Send + 'static,
    L: std::error::Error + Send + 'static,
{
    conditions
        .par_iter_mut()
        .zip(samples.par_iter())
        .map(|(cond, &cond_samples)| {
            let batch = TrajectoryBatch::from_samples(cond_samples).map_err(numerics("samples"))?;
            let index = cond.condition as u64;
            let prior_seed = derive(run_seed, Stream::DynamicsPrior, iteration as u64, index, 0);
            cond.dynamics_prior
                .update(&batch, GmmInit::Seeded(prior_seed))
                .map_err(numerics(format!(
                    "dynamics prior of condition {}",
                    cond.name
                )))?;
            let dynamics = fit_dynamics_with_prior(&batch, &cond.dynamics_prior, regularization)
                .map_err(numerics(format!("dynamics fit of condition {}", cond.name)))?;
            let (initial_mean, initial_covariance) = initial_state(cond_samples);
            Ok(ConditionModel {
                batch,
                dynamics,
                initial_mean,
                initial_covariance,
            })
        })
        .collect()
}
