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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::*;
    use lfd_core::badmm::BadmmDuals;

    /// μ(x) = W x + b with a fixed diagonal variance.
    #[derive(Debug, Clone)]
    struct Affine {
        /// dU x dX, row-major.
        w: Vec<f64>,
        b: Vec<f64>,
        var: Vec<f64>,
    }

    impl GlobalPolicy for Affine {
        fn action_dim(&self) -> usize {
            self.b.len()
        }
        fn mean_action(&self, state: &[f64], action: &mut [f64]) {
            let dx = state.len();
            for (a, u) in action.iter_mut().enumerate() {
                *u = self.b[a] + (0..dx).map(|j| self.w[a * dx + j] * state[j]).sum::<f64>();
            }
        }
        fn action_variance(&self) -> &[f64] {
            &self.var
        }
    }

    /// A learner that does not learn: it records what the policy step asked of it.
    struct Recorder {
        policy: Affine,
        normalisations: usize,
        fits: Vec<(usize, FitSettings)>,
    }

    impl PolicyLearner for Recorder {
        type Error = NoError;
        type Policy = Affine;
        fn policy(&self) -> &Affine {
            &self.policy
        }
        fn is_normalised(&self) -> bool {
            self.normalisations > 0
        }
        fn fit_normalisation(&mut self, _batch: &RegressionBatch) {
            self.normalisations += 1;
        }
        /// The loss is the number of rows, so that the caller's return value can be traced.
        fn fit(&mut self, batch: &RegressionBatch, settings: &FitSettings) -> Result<f64, NoError> {
            self.fits.push((batch.len(), *settings));
            Ok(batch.len() as f64)
        }
    }

    /// Two steps, dX = 2, dU = 1: K_0 = (1, -1), K_1 = (0.5, 2), k = (0.2, -0.1),
    /// Σ = (0.5, 0.25).
    fn controller() -> LinearGaussianController {
        LinearGaussianController::new(
            2,
            2,
            1,
            vec![1.0, -1.0, 0.5, 2.0],
            vec![0.2, -0.1],
            vec![0.5, 0.25],
        )
        .unwrap()
    }

    /// λ_K,0 = (0.1, 0.2), λ_K,1 = (-0.3, 0), λ_k = (0.05, 0.4), ν = (0.5, 2).
    fn duals() -> BadmmDuals {
        BadmmDuals::from_parts(
            2,
            2,
            1,
            vec![0.1, 0.2, -0.3, 0.0],
            vec![0.05, 0.4],
            vec![0.5, 2.0],
        )
        .unwrap()
    }

    fn two_step_sample(x0: [f64; 2], x1: [f64; 2]) -> Sample {
        sample(0, 2, 1, [x0, x1].concat(), vec![0.0, 0.0])
    }

    /// The conditions, their controllers, samples and policy rollouts.
    type Setup = (
        Vec<ConditionState>,
        Vec<LinearGaussianController>,
        Vec<Vec<Sample>>,
        Vec<Vec<Sample>>,
    );

    /// Condition 0 (the controller and duals above) with one sample and one policy rollout;
    /// condition 1 (open loop u = 3, Σ = 2, λ = 0, ν = 1) with one sample and none.
    fn setup() -> Setup {
        let other = LinearGaussianController::open_loop(2, 2, &[3.0], 2.0).unwrap();
        let mut conditions = vec![
            ConditionState::new(0, "c0", controller(), 1.0, &small_prior()).unwrap(),
            ConditionState::new(1, "c1", other.clone(), 1.0, &small_prior()).unwrap(),
        ];
        conditions[0].duals = duals();
        let samples = vec![
            vec![two_step_sample([1.0, 2.0], [-1.0, 0.5])],
            vec![two_step_sample([4.0, 4.0], [5.0, 5.0])],
        ];
        let policy_samples = vec![vec![two_step_sample([0.0, 1.0], [2.0, 2.0])], vec![]];
        (
            conditions,
            vec![controller(), other],
            samples,
            policy_samples,
        )
    }

    /// BADMM's policy targets (design 4.5, the reference's `_update_policy` with its TODO, the
    /// division by ν_t, done): every row (x, t) of every condition's samples, then its policy
    /// rollouts, gets u* = K_t x + k_t − Σ_t (λ_K,t x + λ_k,t)/ν_t, precision Σ_t⁻¹ of that
    /// condition's controller and weight ν_t; the numbers are worked out here by hand.
    #[test]
    fn badmm_targets_are_the_controllers_actions_shifted_by_the_multipliers() {
        let (conditions, controllers, samples, policy_samples) = setup();
        let s: Vec<&[Sample]> = samples.iter().map(Vec::as_slice).collect();
        let p: Vec<&[Sample]> = policy_samples.iter().map(Vec::as_slice).collect();
        let batch = policy_regression(&conditions, &controllers, &s, &p);
        // Condition 0, sample x_0 = (1, 2): K x + k = 1 - 2 + 0.2 = -0.8;
        // λ(x) = 0.1 + 0.4 + 0.05 = 0.55; shift 0.5 · 0.55 / 0.5 = 0.55.
        // x_1 = (-1, 0.5): -0.5 + 1 - 0.1 = 0.4; λ = 0.3 + 0.4 = 0.7; shift 0.25 · 0.7 / 2.
        // Policy rollout x_0 = (0, 1): -1 + 0.2 = -0.8; λ = 0.2 + 0.05; shift 0.25.
        // x_1 = (2, 2): 1 + 4 - 0.1 = 4.9; λ = -0.6 + 0.4 = -0.2; shift 0.25 · -0.2 / 2.
        // Condition 1: u = 3 with λ = 0.
        let expected_targets = [
            -0.8 - 0.55,
            0.4 - 0.25 * 0.7 / 2.0,
            -0.8 - 0.25,
            4.9 + 0.25 * 0.2 / 2.0,
            3.0,
            3.0,
        ];
        assert_eq!(batch.len(), 6);
        for (got, want) in batch.targets.iter().zip(expected_targets) {
            assert_close(*got, want, 1e-12, "target");
        }
        assert_eq!(
            batch.states,
            [1.0, 2.0, -1.0, 0.5, 0.0, 1.0, 2.0, 2.0, 4.0, 4.0, 5.0, 5.0]
        );
        assert_all_close(
            &batch.precisions,
            &[2.0, 4.0, 2.0, 4.0, 0.5, 0.5],
            "precision",
        );
        assert_eq!(batch.weights, [0.5, 2.0, 0.5, 2.0, 1.0, 1.0]);
    }

    /// MDGPS's S-step regresses onto the new controllers' mean actions u = K_t x + k_t, with
    /// no multiplier shift (λ is BADMM's) and only the samples' rows; precision Σ_t⁻¹, weight
    /// ν_t.
    #[test]
    fn s_step_targets_are_the_controllers_mean_actions() {
        let (conditions, controllers, samples, _) = setup();
        let s: Vec<&[Sample]> = samples.iter().map(Vec::as_slice).collect();
        let batch = supervised_regression(&conditions, &controllers, &s);
        let expected = [-0.8, 0.4, 3.0, 3.0];
        assert_eq!(batch.len(), expected.len());
        for (got, want) in batch.targets.iter().zip(expected) {
            assert_close(*got, want, 1e-12, "target");
        }
        assert_eq!(batch.states, [1.0, 2.0, -1.0, 0.5, 4.0, 4.0, 5.0, 5.0]);
        assert_all_close(&batch.precisions, &[2.0, 4.0, 0.5, 0.5], "precision");
        assert_eq!(batch.weights, [0.5, 2.0, 1.0, 1.0]);
    }

    /// The policy step fixes the normalisation once, at the first update only (the
    /// reference's `policy_opt` computes its scale and bias once), passes the optimiser
    /// settings through, shuffles by (run seed, outer, inner iteration) — the same update
    /// the same order, so a resumed run repeats it, and another update another order — and
    /// returns the learner's loss.
    #[test]
    fn the_policy_update_normalises_once_and_seeds_its_shuffle_by_place() {
        let mut learner = Recorder {
            policy: Affine {
                w: vec![0.0, 0.0],
                b: vec![0.0],
                var: vec![1.0],
            },
            normalisations: 0,
            fits: Vec::new(),
        };
        let settings = PolicyFitSettings {
            epochs: 3,
            batch_size: 7,
            learning_rate: 1e-3,
            weight_decay: 1e-5,
            early_stopping: None,
        };
        let (conditions, controllers, samples, _) = setup();
        let s: Vec<&[Sample]> = samples.iter().map(Vec::as_slice).collect();
        let batch = supervised_regression(&conditions, &controllers, &s);
        let places = [(0, 1), (1, 0), (0, 1)];
        for (k, i) in places {
            let loss = policy_update(&mut learner, &batch, &settings, 42, k, i).unwrap();
            assert_eq!(loss, batch.len() as f64);
        }
        assert_eq!(learner.normalisations, 1);
        let seeds: Vec<u64> = learner.fits.iter().map(|(_, f)| f.shuffle_seed).collect();
        assert_eq!(seeds[0], derive(42, Stream::PolicyShuffle, 0, 1, 0));
        assert_ne!(seeds[0], seeds[1]);
        assert_eq!(seeds[0], seeds[2]);
        let (_, fit) = learner.fits[0];
        assert_eq!(
            (
                fit.epochs,
                fit.batch_size,
                fit.learning_rate,
                fit.weight_decay
            ),
            (3, 7, 1e-3, 1e-5)
        );
    }

    /// Σ_π's diagonal tiled over T: [T, dU, dU] with diag(σ²) at every step.
    #[test]
    fn the_policy_covariance_is_its_diagonal_at_every_step() {
        let policy = Affine {
            w: vec![0.0; 4],
            b: vec![0.0; 2],
            var: vec![0.1, 0.4],
        };
        assert_eq!(
            policy_covariance(&policy, 2),
            [0.1, 0.0, 0.0, 0.4, 0.1, 0.0, 0.0, 0.4]
        );
    }

    /// The linearisation of a policy that is already linear, μ(x) = 0.7 x − 0.3, is that
    /// policy: every point [x, μ(x)] lies on the line, so the conditional fit (with any
    /// prior fitted to the same points) gives K_π = 0.7, k_π = −0.3 and a conditional
    /// variance of ~0, to which the policy's own Σ_π (0.05) is added; and the policy's means
    /// at the samples are μ(x) there. Two conditions, each with its own samples.
    #[test]
    fn a_linear_policy_linearises_to_itself() {
        let policy = Affine {
            w: vec![0.7],
            b: vec![-0.3],
            var: vec![0.05],
        };
        let learner = Recorder {
            policy: policy.clone(),
            normalisations: 1,
            fits: Vec::new(),
        };
        const T: usize = 3;
        let states: [Vec<Vec<f64>>; 2] = [
            vec![
                vec![0.0, 0.5, 1.1],
                vec![0.2, 0.9, 1.4],
                vec![-0.3, 0.1, 0.8],
                vec![0.4, 1.2, 2.0],
            ],
            vec![
                vec![-1.0, -2.0, -2.5],
                vec![-0.5, -1.4, -3.0],
                vec![-1.2, -1.9, -2.2],
                vec![-0.8, -1.1, -2.9],
            ],
        ];
        let samples: Vec<Vec<Sample>> = states
            .iter()
            .enumerate()
            .map(|(c, xs)| {
                xs.iter()
                    .map(|x| sample(c, 1, 1, x.clone(), vec![0.0; T]))
                    .collect()
            })
            .collect();
        let slices: Vec<&[Sample]> = samples.iter().map(Vec::as_slice).collect();
        let dynamics = Scalar {
            a: 1.0,
            b: 1.0,
            f: 0.0,
            noise: 1.0,
        }
        .dynamics(T);
        let models: Vec<ConditionModel> = states
            .iter()
            .map(|xs| model(dynamics.clone(), (0.0, 1.0), xs))
            .collect();
        let mut conditions = vec![
            condition(0, open_loop(T, 0.0, 1.0), 1.0),
            condition(1, open_loop(T, 0.0, 1.0), 1.0),
        ];
        let covariance = policy_covariance(&policy, T);
        let around = linearise_policy::<NoError, Recorder>(
            &mut conditions,
            &learner,
            &models,
            &slices,
            &covariance,
            (7, 0, 0),
        )
        .unwrap();
        for (c, xs) in states.iter().enumerate() {
            let means: Vec<f64> = xs.concat().iter().map(|x| 0.7 * x - 0.3).collect();
            for (got, want) in around[c].means.iter().zip(&means) {
                assert_close(*got, *want, 1e-12, "policy mean at a sample");
            }
            let lin = &around[c].linearisation;
            for t in 0..T {
                let (k, b, var) = gain_bias_var(lin, t);
                assert_close(k, 0.7, 1e-5, "K_π");
                assert_close(b, -0.3, 1e-5, "k_π");
                assert_close(var, 0.05, 1e-5, "S_π");
            }
        }
    }
}
