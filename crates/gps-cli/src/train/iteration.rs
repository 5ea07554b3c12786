//! One outer iteration of guided policy search with demonstration selection (the paper's
//! Algorithm 1, docs/design.md 7), as a function of the training state:
//!
//! 1. N samples of every local controller on the environment (parallel, seeded); beyond the
//!    paper, noise-free rollouts of the policy (they join its regression data) and one of
//!    every controller (logged only);
//! 2. correspondence weights a_ijt between controllers and demonstrations (4.1), from the
//!    samples' object-centric Gaussians, and each controller's LfD cost (4.2);
//! 3. dynamics fit per condition with the GMM prior (4.3); step-size update (4.5);
//! 4. n BADMM inner iterations (4.5): policy update, policy linearisation, dual step, and
//!    the KL-constrained LQG of every controller on the BADMM-augmented cost.

use std::time::Instant;

use lfd_core::badmm::{
    laplace_cost, laplace_objective, laplace_policy_kl, sample_policy_kl, DualRates,
    ObjectiveEstimates, PolicyWeightRule, StepSizeRule,
};
use lfd_core::correspondence::{correspondence_weights, CorrespondenceMode, CorrespondenceOptions};
use lfd_core::demo_targets::DemoTargets;
use lfd_core::dynamics_fit::fit_dynamics_with_prior;
use lfd_core::exploration_noise::{smoothed_noise, NoiseSmoothing, PrecomputedNoiseController};
use lfd_core::gmm::GmmInit;
use lfd_core::lfd_cost::{lfd_cost, sample_cost};
use lfd_core::lqg::{
    dual_gradient_descent, forward_pass, BadmmAugmentation, DualResult, DualSettings,
};
use lfd_core::policy_linearisation::fit_policy_linearisation;
use lfd_core::trajectory_batch::TrajectoryBatch;
use lfd_core::{
    Environment, LfdError, LinearDynamics, LinearGaussianController, NoiseFreeController,
    QuadraticCost, Sample, StateLayout,
};
use rayon::prelude::*;

use super::seeds::{derive, Stream};
use super::state::{ConditionState, PreviousIteration, TrainState};
use crate::config::{Selection, TrainConfig};
use crate::error::CliError;
use crate::policy::{MeanPolicy, PolicyNetwork, RegressionBatch, TrainSettings};

/// Regulariser added to the diagonal of the samples' object-centric covariance (m², (m/s)²)
/// before the KL to the demonstrations: the covariance of 5 samples in 12 dimensions is
/// singular.
const OBJECT_COVARIANCE_FLOOR: f64 = 1e-6;
/// Floor of the initial-state variance per coordinate, as in the public GPS code.
const INITIAL_VARIANCE_FLOOR: f64 = 1e-6;

/// What one iteration produced besides the new state: for logs and reports.
pub struct IterationOutcome {
    /// samples[c][n].
    pub samples: Vec<Vec<Sample>>,
    /// The success measures of every sample, measures[c][n].
    pub measures: Vec<Vec<hand_sim::Measures>>,
    /// The recording of sample 0 of each condition.
    pub recordings: Vec<hand_sim::RolloutRecording>,
    /// The success measures of the noise-free policy rollouts, [c][r] (none in iteration 0
    /// or with `samples.policy_rollouts = 0`).
    pub policy_measures: Vec<Vec<hand_sim::Measures>>,
    /// The success measures of one noise-free rollout (u = K x + k) of every condition's
    /// sampling controller, [c]: where they fall short of `measures`, the controller's
    /// success comes from its exploration noise, which a deterministic policy cannot copy.
    pub controller_mean_measures: Vec<hand_sim::Measures>,
    /// Per condition: normalised correspondence weights [T, D].
    pub correspondence: Vec<Vec<f64>>,
    /// Per condition: the mean LfD cost of its samples.
    pub mean_cost: Vec<f64>,
    /// Per condition: KL of the last controller update, its budget ε = base_kl_step ·
    /// step multiplier · T, and the η it used.
    pub update_kl: Vec<f64>,
    pub kl_budget: Vec<f64>,
    pub kl_multiplier: Vec<f64>,
    /// Per condition: why the condition kept its controller this iteration, if it did.
    pub rejections: Vec<Option<UpdateRejection>>,
    /// Per condition: the mean policy-controller KL per step after the update.
    pub policy_kl: Vec<f64>,
    pub policy_loss: f64,
    pub seconds: Timings,
}

/// Why a controller update was rejected, so that its condition kept the controller it
/// sampled with (the anchor of the trust region, which lies within it at any budget).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum UpdateRejection {
    /// The η search ended with a KL outside the trust region ([`within_trust_region`]).
    KlOverBudget,
    /// No η up to the backward pass's limit made every Q_uu positive definite
    /// ([`LfdError::EtaLimit`]). The reference stops training here; the anchor is the
    /// η → ∞ limit of the update, so keeping it is the same decision as for
    /// [`UpdateRejection::KlOverBudget`].
    QuuNotPositiveDefinite,
}

/// Wall-clock time of the parts of an iteration.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Timings {
    pub sampling: f64,
    pub dynamics_fit: f64,
    pub trajectory_optimisation: f64,
    pub policy_training: f64,
}

fn numerics(context: impl Into<String>) -> impl FnOnce(LfdError) -> CliError {
    let context = context.into();
    move |source| CliError::Numerics { context, source }
}

/// Everything fixed during a run: the scene, its layout, the demonstrations' targets.
pub struct Problem<'a> {
    pub scene: &'a hand_sim::Scene,
    pub layout: &'a StateLayout,
    pub targets: &'a DemoTargets,
    pub config: &'a TrainConfig,
}

/// Samples [c][n], their measures [c][n], and the recording of sample 0 of each condition.
type CollectedSamples = (
    Vec<Vec<Sample>>,
    Vec<Vec<hand_sim::Measures>>,
    Vec<hand_sim::RolloutRecording>,
);

/// Policy rollouts [c][r] and their measures [c][r].
type PolicyRollouts = (Vec<Vec<Sample>>, Vec<Vec<hand_sim::Measures>>);

/// Runs `per_condition` rollouts of every condition in parallel and returns their results
/// [c][r]. `rollout(c, r, seed)` runs rollout r of condition c with the seed derived from
/// (run seed, `stream`, iteration, scene index of c, r), so the order of execution does not
/// matter, and a condition draws the same seeds whichever other conditions are trained with it.
fn rollouts_by_condition<R: Send>(
    problem: &Problem,
    conditions: &[ConditionState],
    iteration: usize,
    per_condition: usize,
    stream: Stream,
    rollout: impl Fn(usize, usize, u64) -> Result<R, CliError> + Sync,
) -> Result<Vec<Vec<R>>, CliError> {
    let jobs: Vec<(usize, usize)> = (0..conditions.len())
        .flat_map(|c| (0..per_condition).map(move |r| (c, r)))
        .collect();
    let results: Vec<_> = jobs
        .par_iter()
        .map(|&(c, r)| {
            let seed = derive(
                problem.config.seed,
                stream,
                iteration as u64,
                conditions[c].condition as u64,
                r as u64,
            );
            rollout(c, r, seed)
        })
        .collect();
    let mut grouped: Vec<Vec<R>> = (0..conditions.len()).map(|_| Vec::new()).collect();
    for (&(c, _), result) in jobs.iter().zip(results) {
        grouped[c].push(result?);
    }
    Ok(grouped)
}

/// Runs N samples of every controller, in parallel. With `controller.smooth_noise_sigma` > 0
/// each sample explores with its own smoothed noise sequence, seeded from (run seed,
/// [`Stream::SmoothedNoise`], iteration, scene index of c, r), instead of the simulator's per-step draws
/// (which the simulator still makes, so its sensor noise is the same either way).
fn collect_samples(
    problem: &Problem,
    state: &TrainState,
    iteration: usize,
) -> Result<CollectedSamples, CliError> {
    let smoothing = problem.config.controller.noise_smoothing();
    let grouped = rollouts_by_condition(
        problem,
        &state.conditions,
        iteration,
        problem.config.samples.per_condition,
        Stream::Rollout,
        |c, r, seed| {
            let cond = &state.conditions[c];
            let simulator_error = |e: hand_sim::SimError| {
                CliError::Simulator(format!("condition {}: {e}", cond.name))
            };
            let Some(smoothing) = smoothing else {
                return problem
                    .scene
                    .rollout_recorded(cond.condition, &cond.controller, seed)
                    .map_err(simulator_error);
            };
            let noise_seed = derive(
                problem.config.seed,
                Stream::SmoothedNoise,
                iteration as u64,
                cond.condition as u64,
                r as u64,
            );
            let policy = smoothed_noise_controller(&cond.controller, smoothing, noise_seed)
                .map_err(numerics(format!("smoothed noise at {}", cond.name)))?;
            problem
                .scene
                .rollout_recorded(cond.condition, &policy, seed)
                .map_err(simulator_error)
        },
    )?;
    let mut samples = Vec::with_capacity(grouped.len());
    let mut measures = Vec::with_capacity(grouped.len());
    let mut recordings = Vec::new();
    for rollouts in grouped {
        let (mut cond_samples, mut cond_measures) = (Vec::new(), Vec::new());
        for (r, (sample, recording, m)) in rollouts.into_iter().enumerate() {
            cond_samples.push(sample);
            cond_measures.push(m);
            if r == 0 {
                recordings.push(recording);
            }
        }
        samples.push(cond_samples);
        measures.push(cond_measures);
    }
    Ok((samples, measures, recordings))
}

/// `controller` exploring with one episode of noise smoothed by `smoothing`, drawn from `seed`.
fn smoothed_noise_controller(
    controller: &LinearGaussianController,
    smoothing: NoiseSmoothing,
    seed: u64,
) -> Result<PrecomputedNoiseController<'_>, LfdError> {
    let (horizon, du) = (controller.horizon(), controller.action_dim());
    let noise = smoothed_noise(horizon, du, smoothing, seed)?;
    PrecomputedNoiseController::new(controller, noise)
}

/// The current policy's noise-free rollouts, [c][r]: `samples.policy_rollouts` per condition,
/// from the second iteration on (before that the policy is untrained).
fn collect_policy_rollouts(
    problem: &Problem,
    state: &TrainState,
    iteration: usize,
) -> Result<PolicyRollouts, CliError> {
    let per_condition = if iteration == 0 {
        0
    } else {
        problem.config.samples.policy_rollouts
    };
    let policy = MeanPolicy(&state.policy);
    let grouped = rollouts_by_condition(
        problem,
        &state.conditions,
        iteration,
        per_condition,
        Stream::PolicyRollout,
        |c, _, seed| {
            let cond = &state.conditions[c];
            problem
                .scene
                .rollout_measured(cond.condition, &policy, seed)
                .map_err(|e| CliError::Simulator(format!("policy at {}: {e}", cond.name)))
        },
    )?;
    Ok(grouped.into_iter().map(|r| r.into_iter().unzip()).unzip())
}

/// One noise-free rollout of every condition's controller, [c].
fn collect_controller_mean_rollouts(
    problem: &Problem,
    state: &TrainState,
    iteration: usize,
) -> Result<Vec<hand_sim::Measures>, CliError> {
    let grouped = rollouts_by_condition(
        problem,
        &state.conditions,
        iteration,
        1,
        Stream::ControllerMeanRollout,
        |c, _, seed| {
            let cond = &state.conditions[c];
            problem
                .scene
                .rollout_measured(cond.condition, &NoiseFreeController(&cond.controller), seed)
                .map(|(_, measures)| measures)
                .map_err(|e| {
                    CliError::Simulator(format!("noise-free controller at {}: {e}", cond.name))
                })
        },
    )?;
    Ok(grouped.into_iter().flatten().collect())
}

/// The Gaussian of x̄_t over a condition's samples: mean [T, k] and covariance [T, k, k]
/// (with [`OBJECT_COVARIANCE_FLOOR`] on the diagonal).
fn object_gaussians(layout: &StateLayout, samples: &[Sample]) -> (Vec<f64>, Vec<f64>) {
    let range = layout.object_range();
    let k = range.len();
    let horizon = samples[0].horizon();
    let n = samples.len() as f64;
    let mut means = vec![0.0; horizon * k];
    let mut covs = vec![0.0; horizon * k * k];
    for t in 0..horizon {
        let mean = &mut means[t * k..(t + 1) * k];
        for s in samples {
            for (m, v) in mean.iter_mut().zip(&s.state(t)[range.clone()]) {
                *m += v / n;
            }
        }
        let cov = &mut covs[t * k * k..(t + 1) * k * k];
        for s in samples {
            let x = &s.state(t)[range.clone()];
            for i in 0..k {
                for j in 0..k {
                    cov[i * k + j] += (x[i] - mean[i]) * (x[j] - mean[j]) / n;
                }
            }
        }
        for i in 0..k {
            cov[i * k + i] += OBJECT_COVARIANCE_FLOOR;
        }
    }
    (means, covs)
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

/// Whether an η search's result may replace the controller: its KL to the anchor is at most
/// 10% over the budget ε, the search's own tolerance. When no η up to the bracket's 1e16
/// meets that, the anchor itself is kept: it is the η → ∞ limit and the one controller
/// certain to lie within the trust region (the reference keeps the result and logs a
/// warning). This happens in the bottle, whose fitted closed-loop dynamics can grow by a
/// factor of about 1.8 per step over 45 of its 60 steps: the cost's curvature, carried back
/// through them, outweighs η = 1e16 at the early steps, and so does the rounding of the
/// backward pass (raising the bound to 1e32 left KLs of 17 and 23 at two of four conditions).
pub fn within_trust_region(kl: f64, kl_budget: f64) -> bool {
    kl <= 1.1 * kl_budget
}

/// Whether a condition's η search may replace its controller: `Ok(None)` accepts the
/// result, `Ok(Some(reason))` keeps the anchor, and any other error stops training.
pub fn rejection_of(
    update: &Result<DualResult, LfdError>,
) -> Result<Option<UpdateRejection>, &LfdError> {
    match update {
        Ok(result) => Ok((!within_trust_region(result.kl_divergence, result.kl_step))
            .then_some(UpdateRejection::KlOverBudget)),
        Err(LfdError::EtaLimit { .. }) => Ok(Some(UpdateRejection::QuuNotPositiveDefinite)),
        Err(other) => Err(other),
    }
}

/// J = Σ_t E[ℓ_t] + Σ_t ν_t KL_t under the controller's Laplace (forward-pass) marginals.
#[allow(clippy::too_many_arguments)]
fn laplace_estimate(
    controller: &LinearGaussianController,
    dynamics: &LinearDynamics,
    x0: (&[f64], &[f64]),
    cost: &QuadraticCost,
    policy_linearisation: &LinearGaussianController,
    policy_weight: &[f64],
) -> Result<f64, LfdError> {
    let marginals = forward_pass(controller, dynamics, x0.0, x0.1)?;
    let cost_t = laplace_cost(&marginals, cost)?;
    let kl_t = laplace_policy_kl(&marginals, controller, policy_linearisation)?;
    laplace_objective(&cost_t, &kl_t, policy_weight)
}

/// The regression data of BADMM's policy step from every condition's controller samples and
/// policy rollouts: targets u = K x + k - Σ λ(x) / ν_t (the controller's mean shifted by the
/// multipliers, λ(x) = λ_K x + λ_k), precision Σ⁻¹ of the controller, weight ν_t.
fn policy_regression(
    state: &TrainState,
    controllers: &[LinearGaussianController],
    samples: &[Vec<Sample>],
    policy_rollouts: &[Vec<Sample>],
) -> RegressionBatch {
    let mut batch = RegressionBatch {
        states: Vec::new(),
        targets: Vec::new(),
        precisions: Vec::new(),
        weights: Vec::new(),
    };
    for (c, (cond, controller)) in state.conditions.iter().zip(controllers).enumerate() {
        let (dx, du) = (controller.state_dim(), controller.action_dim());
        let mut u = vec![0.0; du];
        for s in samples[c].iter().chain(&policy_rollouts[c]) {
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

/// The policy's mean actions at every sample state of one condition, [N, T, dU].
fn policy_means(network: &PolicyNetwork, samples: &[Sample]) -> Vec<f64> {
    let du = network.snapshot().action_dim;
    let mut out = Vec::with_capacity(samples.len() * samples[0].horizon() * du);
    let mut u = vec![0.0; du];
    for s in samples {
        for t in 0..s.horizon() {
            network.snapshot().mean_action(s.state(t), &mut u);
            out.extend_from_slice(&u);
        }
    }
    out
}

/// The policy's diagonal covariance tiled over T, [T, dU, dU].
fn policy_covariance(network: &PolicyNetwork, horizon: usize) -> Vec<f64> {
    let var = &network.snapshot().action_variance;
    let du = var.len();
    let mut cov = vec![0.0; horizon * du * du];
    for t in 0..horizon {
        for a in 0..du {
            cov[t * du * du + a * du + a] = var[a];
        }
    }
    cov
}

/// Runs outer iteration `state.completed_iterations` and returns the next state.
pub fn run_iteration(
    problem: &Problem,
    mut state: TrainState,
    network: &mut PolicyNetwork,
    mut progress: impl FnMut(&str),
) -> Result<(TrainState, IterationOutcome), CliError> {
    let config = problem.config;
    let k = state.completed_iterations;
    let horizon = problem.scene.horizon();
    let conditions = state.conditions.len();
    let mut seconds = Timings::default();

    // 1. Samples.
    progress("sampling");
    let clock = Instant::now();
    let (samples, measures, recordings) = collect_samples(problem, &state, k)?;
    let (policy_rollouts, policy_measures) = collect_policy_rollouts(problem, &state, k)?;
    let controller_mean_measures = collect_controller_mean_rollouts(problem, &state, k)?;
    seconds.sampling = clock.elapsed().as_secs_f64();

    // 2. Correspondence weights and costs.
    let clock = Instant::now();
    let k_obj = problem.layout.object_dim();
    let mut means = vec![0.0; horizon * conditions * k_obj];
    let mut covs = vec![0.0; horizon * conditions * k_obj * k_obj];
    for (c, cond_samples) in samples.iter().enumerate() {
        let (m, s) = object_gaussians(problem.layout, cond_samples);
        for t in 0..horizon {
            let dst = (t * conditions + c) * k_obj;
            means[dst..dst + k_obj].copy_from_slice(&m[t * k_obj..(t + 1) * k_obj]);
            let dst = (t * conditions + c) * k_obj * k_obj;
            covs[dst..dst + k_obj * k_obj]
                .copy_from_slice(&s[t * k_obj * k_obj..(t + 1) * k_obj * k_obj]);
        }
    }
    let mode = match config.demos.selection {
        Selection::MixtureKl => CorrespondenceMode::Variational,
        Selection::Oracle => CorrespondenceMode::Oracle {
            demo_of_controller: config.demos.oracle_assignment.clone(),
        },
        // The single demonstration is the only one loaded.
        Selection::Single => CorrespondenceMode::Oracle {
            demo_of_controller: vec![0; conditions],
        },
    };
    let correspondence = correspondence_weights(
        &means,
        &covs,
        conditions,
        problem.targets,
        &CorrespondenceOptions {
            mode,
            ..Default::default()
        },
    )
    .map_err(numerics("correspondence weights"))?;
    let demos = problem.targets.count();
    let mut costs = Vec::with_capacity(conditions);
    let mut weights_per_condition = Vec::with_capacity(conditions);
    let mut mean_cost = Vec::with_capacity(conditions);
    for (c, cond_samples) in samples.iter().enumerate() {
        let weights: Vec<f64> = (0..horizon)
            .flat_map(|t| correspondence.normalised_at(t, c).to_vec())
            .collect();
        let cost = lfd_cost(
            problem.layout,
            problem.targets,
            &weights,
            config.trajectory.action_penalty,
        )
        .map_err(numerics(format!(
            "LfD cost of condition {}",
            state.conditions[c].name
        )))?;
        let total: f64 = cond_samples
            .iter()
            .map(|s| sample_cost(&cost, s))
            .collect::<Result<Vec<_>, _>>()
            .map_err(numerics("sample cost"))?
            .iter()
            .sum();
        mean_cost.push(total / cond_samples.len() as f64);
        debug_assert_eq!(weights.len(), horizon * demos);
        weights_per_condition.push(weights);
        costs.push(cost);
    }

    // 3. Dynamics.
    progress("dynamics");
    // Each condition's prior and fit use only its own samples; the conditions run in
    // parallel, each with its own seed, so the result does not depend on the thread count.
    let fitted: Vec<(TrajectoryBatch, LinearDynamics)> = state
        .conditions
        .par_iter_mut()
        .zip(samples.par_iter())
        .map(|(cond, cond_samples)| {
            let batch = TrajectoryBatch::from_samples(cond_samples).map_err(numerics("samples"))?;
            let prior_seed = derive(
                config.seed,
                Stream::DynamicsPrior,
                k as u64,
                cond.condition as u64,
                0,
            );
            cond.dynamics_prior
                .update(&batch, GmmInit::Seeded(prior_seed))
                .map_err(numerics(format!(
                    "dynamics prior of condition {}",
                    cond.name
                )))?;
            let fit = fit_dynamics_with_prior(
                &batch,
                &cond.dynamics_prior,
                config.dynamics.regularization,
            )
            .map_err(numerics(format!("dynamics fit of condition {}", cond.name)))?;
            Ok((batch, fit))
        })
        .collect::<Result<_, CliError>>()?;
    let (batches, dynamics): (Vec<_>, Vec<_>) = fitted.into_iter().unzip();
    let initial: Vec<_> = samples.iter().map(|s| initial_state(s)).collect();
    seconds.dynamics_fit = clock.elapsed().as_secs_f64();

    // 4. BADMM inner iterations.
    let rule = StepSizeRule {
        base_kl_step: config.trajectory.base_kl_step,
        min_step_mult: config.trajectory.min_step_multiplier,
        max_step_mult: config.trajectory.max_step_multiplier,
    };
    let rates = DualRates {
        mean_rate: config.badmm.lagrange_step,
        gain_rate: 0.0,
    };
    let weight_rule = PolicyWeightRule::DualGradient {
        step: config.badmm.policy_weight_step,
    };
    let sampling_controllers: Vec<LinearGaussianController> = state
        .conditions
        .iter()
        .map(|c| c.controller.clone())
        .collect();
    let mut new_controllers = sampling_controllers.clone();
    let mut update_kl = vec![0.0; conditions];
    let mut kl_budget = vec![0.0; conditions];
    let mut rejections = vec![None; conditions];
    let mut policy_kl_mean = vec![0.0; conditions];
    let mut policy_loss = f64::NAN;
    let mut policy_linearisations: Vec<LinearGaussianController> = Vec::new();
    let inner = config.trajectory.inner_iterations;
    for inner_iteration in 0..inner {
        // Policy update from the newest controllers.
        if k > 0 || inner_iteration > 0 {
            progress("policy");
            let clock = Instant::now();
            let batch = policy_regression(&state, &new_controllers, &samples, &policy_rollouts);
            if !state.policy_normalised {
                network.fit_normalisation(&batch);
                state.policy_normalised = true;
            }
            policy_loss = network.train(
                &batch,
                &TrainSettings {
                    epochs: config.policy.epochs,
                    batch_size: config.policy.batch_size,
                    learning_rate: config.policy.learning_rate,
                    weight_decay: config.policy.weight_decay,
                    shuffle_seed: derive(
                        config.seed,
                        Stream::PolicyShuffle,
                        k as u64,
                        inner_iteration as u64,
                        0,
                    ),
                },
            )?;
            seconds.policy_training += clock.elapsed().as_secs_f64();
        }
        // Policy linearisation per condition.
        let pol_cov = policy_covariance(network, horizon);
        policy_linearisations.clear();
        let mut all_policy_means = Vec::with_capacity(conditions);
        for (c, cond) in state.conditions.iter_mut().enumerate() {
            let pm = policy_means(network, &samples[c]);
            let snapshot = network.snapshot();
            let prior_seed = derive(
                config.seed,
                Stream::PolicyPrior,
                k as u64,
                inner_iteration as u64,
                cond.condition as u64,
            );
            cond.policy_prior
                .update(
                    &batches[c],
                    |x, u| {
                        snapshot.mean_action(x, u);
                        Ok(())
                    },
                    GmmInit::Seeded(prior_seed),
                )
                .map_err(numerics(format!("policy prior of condition {}", cond.name)))?;
            let dx = batches[c].state_dim();
            let policy_batch = TrajectoryBatch::new(
                samples[c].len(),
                horizon,
                dx,
                snapshot.action_dim,
                batches[c].states().to_vec(),
                pm.clone(),
            )
            .map_err(numerics("policy batch"))?;
            policy_linearisations.push(
                fit_policy_linearisation(&policy_batch, &pol_cov, &cond.policy_prior).map_err(
                    numerics(format!("policy linearisation of condition {}", cond.name)),
                )?,
            );
            all_policy_means.push(pm);
        }
        // Dual step (not before the policy was first trained).
        if k > 0 || inner_iteration > 0 {
            let last = inner_iteration + 1 == inner;
            for (c, cond) in state.conditions.iter_mut().enumerate() {
                cond.duals
                    .dual_step(
                        &new_controllers[c],
                        &policy_linearisations[c],
                        samples[c].len(),
                        batches[c].states(),
                        &all_policy_means[c],
                        rates,
                    )
                    .map_err(numerics("BADMM dual step"))?;
                if last {
                    let kl = sample_policy_kl(
                        &new_controllers[c],
                        samples[c].len(),
                        batches[c].states(),
                        &all_policy_means[c],
                        &pol_cov,
                    )
                    .map_err(numerics("policy KL"))?;
                    cond.duals
                        .update_policy_weights(weight_rule, &kl, cond.previous_policy_kl.as_deref())
                        .map_err(numerics("policy weights"))?;
                    policy_kl_mean[c] = kl.iter().sum::<f64>() / kl.len() as f64;
                    cond.previous_policy_kl = Some(kl);
                }
            }
        }
        // Step size, once per outer iteration, from the previous iteration's estimates.
        if inner_iteration == 0 {
            for (c, cond) in state.conditions.iter_mut().enumerate() {
                if let Some(prev) = &cond.previous {
                    let previous = laplace_estimate(
                        &prev.controller,
                        &prev.dynamics,
                        (&prev.initial_mean, &prev.initial_covariance),
                        &prev.cost,
                        &prev.policy_linearisation,
                        &prev.policy_weight,
                    );
                    let predicted_new = laplace_estimate(
                        &cond.controller,
                        &prev.dynamics,
                        (&prev.initial_mean, &prev.initial_covariance),
                        &prev.cost,
                        &prev.policy_linearisation,
                        &prev.policy_weight,
                    );
                    let actual_new = laplace_estimate(
                        &cond.controller,
                        &dynamics[c],
                        (&initial[c].0, &initial[c].1),
                        &costs[c],
                        &policy_linearisations[c],
                        &cond.duals.policy_weight,
                    );
                    let estimates = ObjectiveEstimates {
                        previous: previous.map_err(numerics("step size"))?,
                        predicted_new: predicted_new.map_err(numerics("step size"))?,
                        actual_new: actual_new.map_err(numerics("step size"))?,
                    };
                    cond.step_multiplier = rule
                        .next_step_mult(cond.step_multiplier, prev.update_kl, horizon, estimates)
                        .map_err(numerics("step size"))?;
                }
            }
        }
        // Controller update: KL-constrained LQG on the BADMM-augmented cost.
        progress("trajectory optimisation");
        let clock = Instant::now();
        let dual_settings = |cond: &ConditionState| DualSettings {
            initial_kl_multiplier: cond.kl_multiplier,
            base_kl_step: config.trajectory.base_kl_step,
            step_mult: cond.step_multiplier,
            ..DualSettings::default()
        };
        let updates: Vec<_> = (0..conditions)
            .into_par_iter()
            .map(|c| {
                let cond = &state.conditions[c];
                let augmentation = BadmmAugmentation::new(
                    &costs[c],
                    &sampling_controllers[c],
                    &policy_linearisations[c],
                    &cond.duals,
                    config.trajectory.max_entropy_weight,
                )?;
                dual_gradient_descent(
                    &dynamics[c],
                    &initial[c].0,
                    &initial[c].1,
                    &augmentation,
                    &sampling_controllers[c],
                    &dual_settings(cond),
                    cond.condition,
                )
            })
            .collect();
        for (c, update) in updates.into_iter().enumerate() {
            let cond = &mut state.conditions[c];
            rejections[c] = rejection_of(&update).map_err(|source| {
                numerics(format!(
                    "trajectory optimisation of condition {}",
                    cond.name
                ))(source.clone())
            })?;
            // A rejected update falls back to the anchor, the sampling controller (not an
            // earlier inner iteration's result); without a result η keeps its value.
            new_controllers[c] = match update {
                Ok(result) => {
                    update_kl[c] = result.kl_divergence;
                    kl_budget[c] = result.kl_step;
                    cond.kl_multiplier = result.kl_multiplier;
                    match rejections[c] {
                        None => result.controller,
                        Some(_) => sampling_controllers[c].clone(),
                    }
                }
                Err(_) => {
                    update_kl[c] = 0.0;
                    kl_budget[c] = dual_settings(cond).kl_budget(horizon);
                    sampling_controllers[c].clone()
                }
            };
        }
        seconds.trajectory_optimisation += clock.elapsed().as_secs_f64();
    }

    // Advance: the new controllers sample next; remember this iteration for the step size.
    let mut kl_multiplier = Vec::with_capacity(conditions);
    for (c, cond) in state.conditions.iter_mut().enumerate() {
        cond.previous = Some(PreviousIteration {
            controller: sampling_controllers[c].clone(),
            dynamics: dynamics[c].clone(),
            initial_mean: initial[c].0.clone(),
            initial_covariance: initial[c].1.clone(),
            cost: costs[c].clone(),
            policy_linearisation: policy_linearisations[c].clone(),
            policy_weight: cond.duals.policy_weight.clone(),
            // The step actually taken: none when the update was rejected.
            update_kl: if rejections[c].is_some() {
                0.0
            } else {
                update_kl[c]
            },
        });
        cond.controller = new_controllers[c].clone();
        kl_multiplier.push(cond.kl_multiplier);
    }
    state.policy = network.snapshot().clone();
    state.completed_iterations = k + 1;
    Ok((
        state,
        IterationOutcome {
            samples,
            measures,
            recordings,
            policy_measures,
            controller_mean_measures,
            correspondence: weights_per_condition,
            mean_cost,
            update_kl,
            kl_budget,
            rejections,
            kl_multiplier,
            policy_kl: policy_kl_mean,
            policy_loss,
            seconds,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_search_without_a_positive_definite_q_uu_keeps_the_controller_and_others_stop() {
        let eta_limit: Result<DualResult, LfdError> = Err(LfdError::EtaLimit {
            condition: 0,
            step: 1,
            eta: 1e16,
            limit: 1e16,
        });
        assert_eq!(
            rejection_of(&eta_limit),
            Ok(Some(UpdateRejection::QuuNotPositiveDefinite))
        );
        let bad_input: Result<DualResult, LfdError> = Err(LfdError::Format("dynamics".into()));
        assert!(rejection_of(&bad_input).is_err());
    }
}
