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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::*;

    const T: usize = 4;
    const N: usize = 6;

    /// N noise-free rollouts of x' = a x + b u + f from x_0 = 0.3 i - 0.5 with actions that
    /// vary over samples and steps (so that (x, u) spans the plane at every step).
    fn rollouts(condition: usize, (a, b, f): (f64, f64, f64)) -> Vec<Sample> {
        (0..N)
            .map(|i| {
                let mut x = 0.3 * i as f64 - 0.5;
                let (mut xs, mut us) = (Vec::new(), Vec::new());
                for t in 0..T {
                    let u = (1.3 * i as f64 + 0.7 * t as f64 + condition as f64).sin();
                    xs.push(x);
                    us.push(u);
                    x = a * x + b * u + f;
                }
                sample(condition, 1, 1, xs, us)
            })
            .collect()
    }

    fn fit(conditions: &mut [ConditionState], samples: &[Vec<Sample>]) -> Vec<ConditionModel> {
        let slices: Vec<&[Sample]> = samples.iter().map(Vec::as_slice).collect();
        fit_dynamics::<NoError, NoError>(conditions, &slices, 9, 0, 1e-6).unwrap()
    }

    fn fresh(index: usize) -> ConditionState {
        condition(index, open_loop(T, 0.0, 1.0), 0.01)
    }

    /// Tuples (x_t, u_t, x_t+1) that lie exactly on x' = a x + b u + f make every Gaussian
    /// fitted to them (the samples' and the prior's clusters) degenerate along that plane, so
    /// the conditional x' | (x, u) is the system itself: F_t = (a, b), f_t = f at every
    /// t < T − 1, the last step left at zero as in the reference. Two conditions with
    /// different systems each recover their own (each fits its own samples only, and its
    /// prior holds its own N trajectories); x_0's Gaussian is the samples' mean and variance
    /// (divisor N).
    #[test]
    fn each_condition_recovers_its_own_noise_free_linear_system() {
        let systems = [(0.8, 0.5, 0.1), (-0.6, 1.5, -0.2)];
        let samples: Vec<Vec<Sample>> = (0..2).map(|c| rollouts(c, systems[c])).collect();
        let mut conditions = vec![fresh(0), fresh(1)];
        let models = fit(&mut conditions, &samples);
        for (c, &(a, b, f)) in systems.iter().enumerate() {
            let d = &models[c].dynamics;
            for t in 0..T - 1 {
                assert_close(d.matrix_at(t)[0], a, 1e-4, "a");
                assert_close(d.matrix_at(t)[1], b, 1e-4, "b");
                assert_close(d.offset_at(t)[0], f, 1e-4, "f");
                assert!(
                    d.covariance_at(t)[0].abs() < 1e-4,
                    "noise {}",
                    d.covariance_at(t)[0]
                );
            }
            assert_eq!(d.matrix_at(T - 1), [0.0, 0.0]);
            assert_eq!(models[c].batch.count(), N);
            let history = conditions[c].dynamics_prior.history().unwrap();
            assert_eq!(history.count(), N);
            assert_eq!(history.state(0, 0), samples[c][0].state(0));
            let x0: Vec<f64> = (0..N).map(|i| 0.3 * i as f64 - 0.5).collect();
            let mean = x0.iter().sum::<f64>() / N as f64;
            let var = x0.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / N as f64;
            assert_close(models[c].initial_mean[0], mean, 1e-12, "x_0 mean");
            assert_close(models[c].initial_covariance[0], var, 1e-12, "x_0 variance");
        }
    }

    /// A condition's prior is seeded by its environment index, not by its position among the
    /// conditions trained: fitted alone or after another condition, and on one thread or many,
    /// it gives the same dynamics to the bit (so that runs over different condition sets and
    /// thread counts agree, design section 8).
    #[test]
    fn a_conditions_fit_does_not_depend_on_the_others_or_the_threads() {
        // Noise on top of the plane, so that the prior's clusters (and so its seed) matter.
        let noisy = |c: usize| -> Vec<Sample> {
            rollouts(c, (0.9, 0.4, 0.0))
                .into_iter()
                .enumerate()
                .map(|(i, s)| {
                    let xs: Vec<f64> = (0..T)
                        .map(|t| s.state(t)[0] + 0.05 * (3.1 * i as f64 + 1.7 * t as f64).cos())
                        .collect();
                    sample(c, 1, 1, xs, s.actions().to_vec())
                })
                .collect()
        };
        let together = fit(&mut [fresh(0), fresh(1)], &[noisy(0), noisy(1)]);
        let alone = fit(&mut [fresh(1)], &[noisy(1)]);
        assert_eq!(together[1].dynamics, alone[0].dynamics);
        let serial = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let one_thread = serial.install(|| fit(&mut [fresh(0), fresh(1)], &[noisy(0), noisy(1)]));
        for c in 0..2 {
            assert_eq!(together[c].dynamics, one_thread[c].dynamics);
        }
        // Another iteration draws another seed: the prior, and so the fit, differ.
        let mut conditions = [fresh(1)];
        let samples = noisy(1);
        let slices: Vec<&[Sample]> = vec![&samples];
        let later = fit_dynamics::<NoError, NoError>(&mut conditions, &slices, 9, 1, 1e-6).unwrap();
        assert_ne!(later[0].dynamics, alone[0].dynamics);
    }

    /// x_0 ~ N(mean, diag(max(var, 1e-6))): per coordinate the samples' mean and variance
    /// (divisor N), no covariance between coordinates even when the samples correlate them
    /// (x_0,1 = 2 x_0,0 here), and the floor where they agree (x_0,2 = 5 in every sample).
    #[test]
    fn the_initial_state_is_diagonal_with_a_floor() {
        let samples: Vec<Sample> = [1.0, 3.0, 2.0]
            .iter()
            .map(|&x| sample(0, 3, 1, vec![x, 2.0 * x, 5.0], vec![0.0]))
            .collect();
        let (mean, cov) = initial_state(&samples);
        assert_eq!(mean, [2.0, 4.0, 5.0]);
        let expected = [2.0 / 3.0, 0.0, 0.0, 0.0, 8.0 / 3.0, 0.0, 0.0, 0.0, 1e-6];
        for (got, want) in cov.iter().zip(expected) {
            assert_close(*got, want, 1e-12, "x_0 covariance");
        }
    }
}
