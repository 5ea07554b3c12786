//! Algorithm 1, step 1: N samples of every local controller on the environment, in
//! parallel, each from its own derived seed; beyond the paper, noise-free rollouts of the
//! policy (they join its regression data) and one of every controller (logged only), all in
//! one parallel pass.

use lfd_core::exploration_noise::{smoothed_noise, NoiseSmoothing, PrecomputedNoiseController};
use lfd_core::{
    Environment, LfdError, LinearGaussianController, NoiseFreeController, Policy, Sample,
};
use rayon::prelude::*;

use crate::condition::ConditionState;
use crate::error::{numerics, GpsError};
use crate::learner::{MeanPolicy, NoisyPolicy, PolicyLearner};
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

/// Which of an iteration's rollouts a job is, and the seed stream it draws from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// A training sample of the condition's controller.
    Sample = 0,
    /// A noise-free rollout of the policy.
    Policy = 1,
    /// The noise-free rollout of the condition's controller.
    ControllerMean = 2,
}

impl Kind {
    fn stream(self) -> Stream {
        match self {
            Kind::Sample => Stream::Rollout,
            Kind::Policy => Stream::PolicyRollout,
            Kind::ControllerMean => Stream::ControllerMeanRollout,
        }
    }
}

/// One rollout to run: its kind, the condition's position c and its number r in (c, kind).
type Job = (Kind, usize, usize);

/// Every rollout of one iteration: `samples` training samples and `policy` policy rollouts of
/// every condition, then one noise-free controller rollout of each, in that order (the order
/// in which their errors are reported).
fn jobs(conditions: usize, samples: usize, policy: usize) -> Vec<Job> {
    let kind =
        |kind: Kind, n: usize| (0..conditions).flat_map(move |c| (0..n).map(move |r| (kind, c, r)));
    kind(Kind::Sample, samples)
        .chain(kind(Kind::Policy, policy))
        .chain(kind(Kind::ControllerMean, 1))
        .collect()
}

/// Runs every job in one parallel pass, so that no core idles at the end of one kind of
/// rollout while the next waits, and returns the results in job order. `rollout(job, seed)`
/// runs one job with the seed derived from (run seed, the kind's stream, iteration,
/// environment index of c, r): the order of execution does not matter, and a condition draws
/// the same seeds whichever other conditions are trained with it.
fn run_jobs<R: Send, Err: Send>(
    run_seed: u64,
    conditions: &[ConditionState],
    iteration: usize,
    jobs: &[Job],
    rollout: impl Fn(Job, u64) -> Result<R, Err> + Sync,
) -> Vec<Result<R, Err>> {
    jobs.par_iter()
        .map(|&(kind, c, r)| {
            let index = conditions[c].condition as u64;
            let seed = derive(run_seed, kind.stream(), iteration as u64, index, r as u64);
            rollout((kind, c, r), seed)
        })
        .collect()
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

/// The seed of the smoothed noise of sample r of `cond` at `iteration`: (run seed,
/// [`Stream::SmoothedNoise`], iteration, index of c, r).
fn noise_seed(run_seed: u64, cond: &ConditionState, (iteration, r): (usize, usize)) -> u64 {
    let index = cond.condition as u64;
    derive(
        run_seed,
        Stream::SmoothedNoise,
        iteration as u64,
        index,
        r as u64,
    )
}

/// Sample r of `cond`'s controller, from `seed`; sample 0 of each condition is recorded. With
/// noise smoothing each sample explores with its own smoothed noise sequence, seeded by
/// [`noise_seed`], instead of the environment's per-step draws (which it still makes, so its
/// sensor noise is the same either way).
fn controller_sample<E: Environment, L: PolicyLearner>(
    problem: &Problem<E>,
    cond: &ConditionState,
    (iteration, r): (usize, usize),
    seed: u64,
) -> Result<Rollout<E::Report>, IterationError<E, L>> {
    let settings = problem.settings;
    let context = || format!("condition {}", cond.name);
    let Some(smoothing) = settings.samples.noise_smoothing else {
        let environment = problem.environment;
        return rollout::<E, L>(environment, cond, &cond.controller, seed, r == 0, context);
    };
    let noise_seed = noise_seed(settings.seed, cond, (iteration, r));
    let policy = smoothed_noise_controller(&cond.controller, smoothing, noise_seed)
        .map_err(numerics(format!("smoothed noise at {}", cond.name)))?;
    rollout::<E, L>(problem.environment, cond, &policy, seed, r == 0, context)
}

/// Sample r of the policy at `cond` (MDGPS's `sample_on_policy`), its exploration
/// √Σ_π z ([`NoisyPolicy`]) from the same draws a controller's sample would use: the
/// environment's, or the smoothed sequence of [`noise_seed`]. Sample 0 is recorded.
fn policy_sample<E: Environment, L: PolicyLearner>(
    problem: &Problem<E>,
    cond: &ConditionState,
    policy: &L::Policy,
    (iteration, r): (usize, usize),
    seed: u64,
) -> Result<Rollout<E::Report>, IterationError<E, L>> {
    let settings = problem.settings;
    let noise = match settings.samples.noise_smoothing {
        None => None,
        Some(smoothing) => {
            let (horizon, du) = (cond.controller.horizon(), cond.controller.action_dim());
            let noise_seed = noise_seed(settings.seed, cond, (iteration, r));
            let noise = smoothed_noise(horizon, du, smoothing, noise_seed)
                .map_err(numerics(format!("smoothed noise at {}", cond.name)))?;
            Some(noise)
        }
    };
    let noisy = NoisyPolicy::new(policy, noise);
    let context = || format!("policy sample at {}", cond.name);
    rollout::<E, L>(problem.environment, cond, &noisy, seed, r == 0, context)
}

/// Runs this iteration's rollouts of every condition: the training samples (the controllers',
/// or under MDGPS with `sample_on_policy` from the second iteration on, the policy's), the
/// current policy's noise-free rollouts (from the second iteration on; before that the
/// policy is untrained) and one noise-free rollout of every controller, all in one parallel
/// pass.
pub fn collect_rollouts<E: Environment, L: PolicyLearner>(
    problem: &Problem<E>,
    conditions: &[ConditionState],
    learner: &L,
    iteration: usize,
) -> Result<Vec<ConditionRollouts<E::Report>>, IterationError<E, L>> {
    let (environment, settings) = (problem.environment, problem.settings);
    let policy_rollouts = if iteration == 0 {
        0
    } else {
        settings.samples.policy_rollouts
    };
    let on_policy = settings.algorithm.samples_on_policy(iteration);
    let global = learner.policy();
    let policy = MeanPolicy(global);
    let jobs = jobs(
        conditions.len(),
        settings.samples.per_condition,
        policy_rollouts,
    );
    let results = run_jobs(
        settings.seed,
        conditions,
        iteration,
        &jobs,
        |(kind, c, r), seed| {
            let cond = &conditions[c];
            match kind {
                Kind::Sample if on_policy => {
                    policy_sample::<E, L>(problem, cond, global, (iteration, r), seed)
                }
                Kind::Sample => controller_sample::<E, L>(problem, cond, (iteration, r), seed),
                Kind::Policy => rollout::<E, L>(environment, cond, &policy, seed, false, || {
                    format!("policy at {}", cond.name)
                }),
                Kind::ControllerMean => {
                    let controller = NoiseFreeController(&cond.controller);
                    rollout::<E, L>(environment, cond, &controller, seed, false, || {
                        format!("noise-free controller at {}", cond.name)
                    })
                }
            }
        },
    );
    group(conditions.len(), &jobs, results)
}

/// The results of `jobs`, grouped by condition into its rollouts, or the first error in job
/// order. `jobs` holds one [`Kind::ControllerMean`] job per condition.
fn group<R, Err>(
    conditions: usize,
    jobs: &[Job],
    results: Vec<Result<Rollout<R>, Err>>,
) -> Result<Vec<ConditionRollouts<R>>, Err> {
    let mut by_kind: Vec<[Vec<Rollout<R>>; 3]> = (0..conditions)
        .map(|_| [Vec::new(), Vec::new(), Vec::new()])
        .collect();
    for (&(kind, c, _), result) in jobs.iter().zip(results) {
        by_kind[c][kind as usize].push(result?);
    }
    Ok(by_kind
        .into_iter()
        .map(|[samples, policy, mut mean]| {
            let (samples, sample_reports) = samples.into_iter().unzip();
            let (policy_samples, policy_reports) = policy.into_iter().unzip();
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A one-step sample whose seed names the job it came from.
    fn sample(tag: u64) -> Sample {
        Sample::new(0, tag, 1, 1, vec![0.0], vec![0.0]).unwrap()
    }

    fn tag((kind, c, r): Job) -> u64 {
        100 * kind as u64 + 10 * c as u64 + r as u64
    }

    #[test]
    fn every_rollout_is_one_job_and_each_lands_with_its_condition_and_kind() {
        let jobs = jobs(2, 3, 2);
        assert_eq!(jobs.len(), 2 * (3 + 2 + 1));
        let results: Vec<Result<Rollout<u64>, ()>> =
            jobs.iter().map(|&j| Ok((sample(tag(j)), tag(j)))).collect();
        let grouped = group(2, &jobs, results).unwrap();
        for (c, g) in grouped.iter().enumerate() {
            let c = c as u64;
            let seeds = |s: &[Sample]| s.iter().map(|s| s.seed).collect::<Vec<_>>();
            assert_eq!(seeds(&g.samples), [10 * c, 10 * c + 1, 10 * c + 2]);
            assert_eq!(g.sample_reports, [10 * c, 10 * c + 1, 10 * c + 2]);
            assert_eq!(seeds(&g.policy_samples), [100 + 10 * c, 101 + 10 * c]);
            assert_eq!(g.policy_reports, [100 + 10 * c, 101 + 10 * c]);
            assert_eq!(g.controller_mean, 200 + 10 * c);
        }
    }

    #[test]
    fn the_error_reported_is_the_first_in_job_order() {
        let jobs = jobs(2, 2, 1);
        // A policy rollout of condition 0 and a sample of condition 1 fail; the samples come
        // first, as when they ran before the policy's rollouts.
        let results: Vec<Result<Rollout<u64>, u64>> = jobs
            .iter()
            .map(|&j| match j {
                (Kind::Policy, 0, 0) | (Kind::Sample, 1, 1) => Err(tag(j)),
                _ => Ok((sample(tag(j)), tag(j))),
            })
            .collect();
        assert_eq!(group(2, &jobs, results).err(), Some(11));
    }
}
