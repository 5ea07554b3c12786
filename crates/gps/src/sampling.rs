//! Algorithm 1, step 1: N samples of every local controller on the environment, in
//! parallel, each from its own derived seed; beyond the paper, noise-free rollouts of the
//! policy (they join its regression data) and one of every controller (logged only).

use lfd_core::exploration_noise::{smoothed_noise, NoiseSmoothing, PrecomputedNoiseController};
use lfd_core::{
    Environment, LfdError, LinearGaussianController, NoiseFreeController, Policy, Sample,
};
use rayon::prelude::*;

use crate::condition::ConditionState;
use crate::error::{numerics, GpsError};
use crate::learner::{MeanPolicy, PolicyLearner};
use crate::problem::{IterationError, Problem};
use crate::seeds::{derive, Stream};

/// The rollouts of one iteration for one condition.
pub struct ConditionRollouts<R> {
    pub samples: Vec<Sample>,
    pub sample_reports: Vec<R>,
    pub policy_samples: Vec<Sample>,
    pub policy_reports: Vec<R>,
    pub controller_mean: R,
}

/// A sample and the environment's report of it.
type Rollout<R> = (Sample, R);

/// Rollouts [c][r] of every condition, or the first error.
type RolloutsOrError<E, L> =
    Result<Vec<Vec<Rollout<<E as Environment>::Report>>>, IterationError<E, L>>;

/// Runs `per_condition` rollouts of every condition in parallel and returns them [c][r].
/// `rollout(c, r, seed)` runs rollout r of condition c with the seed derived from (run seed,
/// `stream`, iteration, environment index of c, r), so the order of execution does not
/// matter, and a condition draws the same seeds whichever other conditions are trained with it.
fn rollouts_by_condition<R: Send, Err: Send>(
    run_seed: u64,
    conditions: &[ConditionState],
    iteration: usize,
    per_condition: usize,
    stream: Stream,
    rollout: impl Fn(usize, usize, u64) -> Result<R, Err> + Sync,
) -> Result<Vec<Vec<R>>, Err> {
    let jobs: Vec<(usize, usize)> = (0..conditions.len())
        .flat_map(|c| (0..per_condition).map(move |r| (c, r)))
        .collect();
    let results: Vec<_> = jobs
        .par_iter()
        .map(|&(c, r)| {
            let index = conditions[c].condition as u64;
            let seed = derive(run_seed, stream, iteration as u64, index, r as u64);
            rollout(c, r, seed)
        })
        .collect();
    let mut grouped: Vec<Vec<R>> = (0..conditions.len()).map(|_| Vec::new()).collect();
    for (&(c, _), result) in jobs.iter().zip(results) {
        grouped[c].push(result?);
    }
    Ok(grouped)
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

/// One rollout of `policy` at `cond`, its environment error named by `context`.
fn rollout<E: Environment, L: PolicyLearner>(
    environment: &E,
    cond: &ConditionState,
    policy: &dyn Policy,
    seed: u64,
    record: bool,
    context: impl FnOnce() -> String,
) -> Result<Rollout<E::Report>, IterationError<E, L>> {
    environment
        .rollout_reported(cond.condition, policy, seed, record)
        .map_err(|source| GpsError::Environment {
            context: context(),
            source,
        })
}

/// N samples of every controller; sample 0 of each condition is recorded. With noise
/// smoothing each sample explores with its own smoothed noise sequence, seeded from (run
/// seed, [`Stream::SmoothedNoise`], iteration, index of c, r), instead of the environment's
/// per-step draws (which it still makes, so its sensor noise is the same either way).
fn controller_samples<E: Environment, L: PolicyLearner>(
    problem: &Problem<E>,
    conditions: &[ConditionState],
    iteration: usize,
) -> RolloutsOrError<E, L> {
    let settings = problem.settings;
    let smoothing = settings.samples.noise_smoothing;
    rollouts_by_condition(
        settings.seed,
        conditions,
        iteration,
        settings.samples.per_condition,
        Stream::Rollout,
        |c, r, seed| {
            let cond = &conditions[c];
            let context = || format!("condition {}", cond.name);
            let Some(smoothing) = smoothing else {
                return rollout::<E, L>(
                    problem.environment,
                    cond,
                    &cond.controller,
                    seed,
                    r == 0,
                    context,
                );
            };
            let index = cond.condition as u64;
            let noise_seed = derive(
                settings.seed,
                Stream::SmoothedNoise,
                iteration as u64,
                index,
                r as u64,
            );
            let policy = smoothed_noise_controller(&cond.controller, smoothing, noise_seed)
                .map_err(numerics(format!("smoothed noise at {}", cond.name)))?;
            rollout::<E, L>(problem.environment, cond, &policy, seed, r == 0, context)
        },
    )
}

/// Runs this iteration's rollouts of every condition: the controllers' samples, the current
/// policy's noise-free rollouts (from the second iteration on; before that the policy is
/// untrained) and one noise-free rollout of every controller.
pub fn collect_rollouts<E: Environment, L: PolicyLearner>(
    problem: &Problem<E>,
    conditions: &[ConditionState],
    learner: &L,
    iteration: usize,
) -> Result<Vec<ConditionRollouts<E::Report>>, IterationError<E, L>> {
    let (environment, seed) = (problem.environment, problem.settings.seed);
    let samples = controller_samples::<E, L>(problem, conditions, iteration)?;
    let per_condition = if iteration == 0 {
        0
    } else {
        problem.settings.samples.policy_rollouts
    };
    let policy = MeanPolicy(learner.policy());
    let policy_rollouts = rollouts_by_condition(
        seed,
        conditions,
        iteration,
        per_condition,
        Stream::PolicyRollout,
        |c, _, seed| {
            let cond = &conditions[c];
            rollout::<E, L>(environment, cond, &policy, seed, false, || {
                format!("policy at {}", cond.name)
            })
        },
    )?;
    let means = rollouts_by_condition(
        seed,
        conditions,
        iteration,
        1,
        Stream::ControllerMeanRollout,
        |c, _, seed| {
            let cond = &conditions[c];
            let controller = NoiseFreeController(&cond.controller);
            rollout::<E, L>(environment, cond, &controller, seed, false, || {
                format!("noise-free controller at {}", cond.name)
            })
        },
    )?;
    Ok(samples
        .into_iter()
        .zip(policy_rollouts)
        .zip(means)
        .map(|((samples, policy_rollouts), mut mean)| {
            let (samples, sample_reports) = samples.into_iter().unzip();
            let (policy_samples, policy_reports) = policy_rollouts.into_iter().unzip();
            ConditionRollouts {
                samples,
                sample_reports,
                policy_samples,
                policy_reports,
                controller_mean: mean.remove(0).1,
            }
        })
        .collect())
}
