//! One outer iteration of guided policy search with demonstration selection, the paper's
//! Algorithm 1 (docs/design.md 7), in the paper's order:
//!
//! 1. sample every local controller ([`crate::sampling`]);
//! 2. fit the dynamics ([`crate::dynamics`]);
//! 3. correspondence weights and LfD costs ([`crate::demo_selection`]);
//! 4. n BADMM inner iterations ([`badmm_inner_loop`]): policy update, policy linearisation,
//!    dual update, and the trajectory update; the step-size update runs once, at the first
//!    inner iteration, between the dual and the trajectory update, because it compares the
//!    objective under the policy's new linearisation with the previous iteration's estimate.
//!
//! Steps 2 and 3 are independent (each draws from its own seeds), so their order does not
//! change a number.

use std::time::Instant;

use lfd_core::{Environment, LinearGaussianController, Sample};

use crate::condition::{ConditionState, PreviousIteration};
use crate::demo_selection::{condition_costs, ConditionCost};
use crate::dual_step::dual_update;
use crate::dynamics::{fit_dynamics, ConditionModel};
use crate::error::GpsError;
use crate::learner::PolicyLearner;
use crate::outcome::{ConditionOutcome, IterationOutcome, Timings};
use crate::policy_step::{
    linearise_policy, policy_covariance, policy_regression, policy_update, PolicyAround,
};
use crate::problem::{IterationError, Problem};
use crate::sampling::{collect_rollouts, ConditionRollouts};
use crate::step_size::update_step_sizes;
use crate::trajectory_step::{update_controllers, ControllerUpdate};

/// The part of an iteration running, for progress displays.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Sampling,
    Dynamics,
    Policy,
    TrajectoryOptimisation,
}

impl std::fmt::Display for Phase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Phase::Sampling => "sampling",
            Phase::Dynamics => "dynamics",
            Phase::Policy => "policy",
            Phase::TrajectoryOptimisation => "trajectory optimisation",
        })
    }
}

/// What the BADMM inner loop leaves: the last trajectory update and policy linearisation of
/// every condition, the policy KL of the last dual step, and the last policy loss.
struct InnerLoopResult {
    updates: Vec<ControllerUpdate>,
    policy: Vec<PolicyAround>,
    policy_kl: Vec<f64>,
    policy_loss: f64,
}

/// Runs outer iteration `iteration` (0-based): advances every condition's state and the
/// learner, and returns what the iteration did.
pub fn run_iteration<E: Environment, L: PolicyLearner>(
    problem: &Problem<E>,
    conditions: &mut [ConditionState],
    learner: &mut L,
    iteration: usize,
    mut progress: impl FnMut(Phase),
) -> Result<IterationOutcome<E::Report>, IterationError<E, L>> {
    let settings = problem.settings;
    let mut seconds = Timings::default();
    progress(Phase::Sampling);
    let clock = Instant::now();
    let rollouts = collect_rollouts(problem, conditions, learner, iteration)?;
    seconds.sampling = clock.elapsed().as_secs_f64();

    progress(Phase::Dynamics);
    let clock = Instant::now();
    let samples: Vec<&[Sample]> = rollouts.iter().map(|r| r.samples.as_slice()).collect();
    let regularization = settings.dynamics_regularization;
    let models = fit_dynamics(
        conditions,
        &samples,
        settings.seed,
        iteration,
        regularization,
    )?;
    let names: Vec<&str> = conditions.iter().map(|c| c.name.as_str()).collect();
    let layout = problem.environment.layout();
    let costs = condition_costs(
        layout,
        problem.targets,
        &settings.selection,
        &settings.trajectory,
        &samples,
        &names,
    )?;
    seconds.dynamics_fit = clock.elapsed().as_secs_f64();

    let anchors: Vec<LinearGaussianController> =
        conditions.iter().map(|c| c.controller.clone()).collect();
    let inner = badmm_inner_loop(
        problem,
        conditions,
        learner,
        iteration,
        &rollouts,
        &models,
        &costs,
        &anchors,
        &mut seconds,
        &mut progress,
    )?;
    advance(conditions, anchors, &models, &costs, &inner);
    Ok(outcome(conditions, rollouts, costs, inner, seconds))
}

/// Step 4: n inner iterations of policy update, policy linearisation, dual update, step-size
/// update (first inner iteration only) and trajectory update. The policy is not updated, nor
/// the duals stepped, before the first trajectory update (iteration 0, inner iteration 0).
#[allow(clippy::too_many_arguments)]
fn badmm_inner_loop<E: Environment, L: PolicyLearner>(
    problem: &Problem<E>,
    conditions: &mut [ConditionState],
    learner: &mut L,
    iteration: usize,
    rollouts: &[ConditionRollouts<E::Report>],
    models: &[ConditionModel],
    costs: &[ConditionCost],
    anchors: &[LinearGaussianController],
    seconds: &mut Timings,
    progress: &mut impl FnMut(Phase),
) -> Result<InnerLoopResult, IterationError<E, L>> {
    let settings = problem.settings;
    let samples: Vec<&[Sample]> = rollouts.iter().map(|r| r.samples.as_slice()).collect();
    let policy_samples: Vec<&[Sample]> = rollouts
        .iter()
        .map(|r| r.policy_samples.as_slice())
        .collect();
    let horizon = problem.environment.horizon();
    let inner = settings.trajectory.inner_iterations;
    let mut controllers = anchors.to_vec();
    let mut result = InnerLoopResult {
        updates: Vec::new(),
        policy: Vec::new(),
        policy_kl: vec![0.0; conditions.len()],
        policy_loss: f64::NAN,
    };
    for i in 0..inner {
        let policy_trained = iteration > 0 || i > 0;
        if policy_trained {
            progress(Phase::Policy);
            let clock = Instant::now();
            let batch = policy_regression(conditions, &controllers, &samples, &policy_samples);
            result.policy_loss = policy_update(
                learner,
                &batch,
                &settings.policy,
                settings.seed,
                iteration,
                i,
            )
            .map_err(GpsError::Learner)?;
            seconds.policy_training += clock.elapsed().as_secs_f64();
        }
        let clock = Instant::now();
        let covariance = policy_covariance(learner.policy(), horizon);
        let seeds = (settings.seed, iteration, i);
        result.policy =
            linearise_policy(conditions, learner, models, &samples, &covariance, seeds)?;
        seconds.policy_linearisation += clock.elapsed().as_secs_f64();
        if policy_trained {
            let last = i + 1 == inner;
            let kl = dual_update(
                conditions,
                &controllers,
                &result.policy,
                models,
                &covariance,
                &settings.badmm,
                last,
            )?;
            if let Some(kl) = kl {
                result.policy_kl = kl;
            }
        }
        if i == 0 {
            update_step_sizes(
                conditions,
                models,
                costs,
                &result.policy,
                &settings.trajectory,
            )?;
        }
        progress(Phase::TrajectoryOptimisation);
        let clock = Instant::now();
        result.updates = update_controllers(
            conditions,
            anchors,
            models,
            costs,
            &result.policy,
            &settings.trajectory,
        )?;
        controllers = result
            .updates
            .iter()
            .map(|u| u.controller.clone())
            .collect();
        seconds.trajectory_optimisation += clock.elapsed().as_secs_f64();
    }
    Ok(result)
}

/// The new controllers sample next; each condition remembers this iteration for the next
/// step-size update.
fn advance(
    conditions: &mut [ConditionState],
    anchors: Vec<LinearGaussianController>,
    models: &[ConditionModel],
    costs: &[ConditionCost],
    inner: &InnerLoopResult,
) {
    for (c, (cond, anchor)) in conditions.iter_mut().zip(anchors).enumerate() {
        let update = &inner.updates[c];
        cond.previous = Some(PreviousIteration {
            controller: anchor,
            dynamics: models[c].dynamics.clone(),
            initial_mean: models[c].initial_mean.clone(),
            initial_covariance: models[c].initial_covariance.clone(),
            cost: costs[c].cost.clone(),
            policy_linearisation: inner.policy[c].linearisation.clone(),
            policy_weight: cond.duals.policy_weight.clone(),
            // The step actually taken: none when the update was rejected.
            update_kl: if update.rejection.is_some() {
                0.0
            } else {
                update.kl
            },
        });
        cond.controller = update.controller.clone();
    }
}

/// The iteration's report per condition.
fn outcome<R>(
    conditions: &[ConditionState],
    rollouts: Vec<ConditionRollouts<R>>,
    costs: Vec<ConditionCost>,
    inner: InnerLoopResult,
    seconds: Timings,
) -> IterationOutcome<R> {
    let per_condition = rollouts
        .into_iter()
        .zip(costs)
        .zip(&inner.updates)
        .zip(&inner.policy_kl)
        .zip(conditions);
    IterationOutcome {
        conditions: per_condition
            .map(
                |((((rollouts, cost), update), &policy_kl), cond)| ConditionOutcome {
                    samples: rollouts.samples,
                    sample_reports: rollouts.sample_reports,
                    policy_reports: rollouts.policy_reports,
                    controller_mean: rollouts.controller_mean,
                    correspondence: cost.weights,
                    mean_cost: cost.mean_cost,
                    update_kl: update.kl,
                    kl_budget: update.kl_budget,
                    kl_multiplier: cond.kl_multiplier,
                    rejection: update.rejection,
                    policy_kl,
                },
            )
            .collect(),
        policy_loss: inner.policy_loss,
        seconds,
    }
}
