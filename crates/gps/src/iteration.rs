//! One outer iteration of guided policy search with demonstration selection, the paper's
//! Algorithm 1 (docs/design.md 7), in the paper's order:
//!
//! 1. sample every local controller ([`crate::sampling`]), or under MDGPS with
//!    `sample_on_policy` the policy;
//! 2. fit the dynamics ([`crate::dynamics`]);
//! 3. correspondence weights and LfD costs ([`crate::demo_selection`]);
//! 4. the algorithm's steps, which share the policy step, the linearisation and the
//!    trajectory step and differ in their anchors and order:
//!    - BADMM ([`badmm_inner_loop`]): n inner iterations of policy update, policy
//!      linearisation, dual update, and the trajectory update; the step-size update runs
//!      once, at the first inner iteration, between the dual and the trajectory update,
//!      because it compares the objective under the policy's new linearisation with the
//!      previous iteration's estimate;
//!    - MDGPS ([`mdgps_steps`]): the policy linearisation, the step-size update, the C-step
//!      (the trajectory update anchored at the linearisation) and the S-step (one policy
//!      update onto the new controllers).
//!
//! Steps 2 and 3 are independent (each draws from its own seeds), so their order does not
//! change a number.

use std::time::Instant;

use lfd_core::badmm::sample_policy_kl;
use lfd_core::{Environment, LinearGaussianController, Sample};

use crate::condition::{ConditionState, PreviousIteration};
use crate::demo_selection::{condition_costs, ConditionCost};
use crate::dual_step::dual_update;
use crate::dynamics::{fit_dynamics, ConditionModel};
use crate::error::{numerics, GpsError};
use crate::learner::PolicyLearner;
use crate::outcome::{ConditionOutcome, IterationOutcome, Timings};
use crate::policy_step::{
    linearise_policy, policy_covariance, policy_means, policy_regression, policy_update,
    supervised_regression, PolicyAround,
};
use crate::problem::{IterationError, Problem};
use crate::sampling::{collect_rollouts, ConditionRollouts};
use crate::settings::{Algorithm, MdgpsSettings};
use crate::step_size::{update_step_sizes, update_step_sizes_mdgps};
use crate::trajectory_step::{update_controllers, ControllerUpdate, TrustRegion};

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

/// What the algorithm's steps leave: the last trajectory update and policy linearisation of
/// every condition, the policy-controller KL of every condition (mean per step), and the
/// last policy loss (None when the steps did not update the policy).
struct StepsResult {
    updates: Vec<ControllerUpdate>,
    policy: Vec<PolicyAround>,
    policy_kl: Vec<f64>,
    policy_loss: Option<f64>,
}

/// What this iteration's steps read besides the conditions and the learner.
struct IterationData<'a, R> {
    iteration: usize,
    rollouts: &'a [ConditionRollouts<R>],
    models: &'a [ConditionModel],
    costs: &'a [ConditionCost],
    /// The controllers that were to sample this iteration (BADMM's trust-region anchors).
    anchors: &'a [LinearGaussianController],
}

impl<R> IterationData<'_, R> {
    /// The training samples of every condition.
    fn samples(&self) -> Vec<&[Sample]> {
        self.rollouts.iter().map(|r| r.samples.as_slice()).collect()
    }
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
    let data = IterationData {
        iteration,
        rollouts: &rollouts,
        models: &models,
        costs: &costs,
        anchors: &anchors,
    };
    let (time, progress) = (&mut seconds, &mut progress);
    let steps = match &settings.algorithm {
        Algorithm::Badmm => badmm_inner_loop(problem, conditions, learner, &data, time, progress),
        Algorithm::Mdgps(mdgps) => {
            mdgps_steps(problem, conditions, learner, &data, mdgps, time, progress)
        }
    }?;
    advance(conditions, anchors, &models, &costs, &steps);
    Ok(outcome(conditions, rollouts, costs, steps, seconds))
}

/// Step 4 under BADMM: n inner iterations of policy update, policy linearisation, dual
/// update, step-size update (first inner iteration only) and trajectory update. The policy is
/// not updated, nor the duals stepped, before the first trajectory update (iteration 0, inner
/// iteration 0).
fn badmm_inner_loop<E: Environment, L: PolicyLearner>(
    problem: &Problem<E>,
    conditions: &mut [ConditionState],
    learner: &mut L,
    data: &IterationData<E::Report>,
    seconds: &mut Timings,
    progress: &mut impl FnMut(Phase),
) -> Result<StepsResult, IterationError<E, L>> {
    let (settings, iteration, models) = (problem.settings, data.iteration, data.models);
    let samples = data.samples();
    let horizon = problem.environment.horizon();
    let inner = settings.trajectory.inner_iterations;
    let mut controllers = data.anchors.to_vec();
    let mut result = StepsResult {
        updates: Vec::new(),
        policy: Vec::new(),
        policy_kl: vec![0.0; conditions.len()],
        policy_loss: None,
    };
    for i in 0..inner {
        let policy_trained = iteration > 0 || i > 0;
        if policy_trained {
            progress(Phase::Policy);
            let clock = Instant::now();
            let loss = badmm_policy_update(problem, conditions, learner, data, &controllers, i);
            result.policy_loss = Some(loss.map_err(GpsError::Learner)?);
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
            let policy = &result.policy;
            update_step_sizes(conditions, models, data.costs, policy, &settings.trajectory)?;
        }
        progress(Phase::TrajectoryOptimisation);
        let clock = Instant::now();
        let region = TrustRegion::Badmm {
            anchors: data.anchors,
            policy: &result.policy,
        };
        result.updates = update_controllers(
            conditions,
            &region,
            models,
            data.costs,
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

/// BADMM's policy update at inner iteration `inner`: the regression batch at every training
/// and policy sample state, targets u = K x + k - Σ λ(x) / ν_t from the `controllers` and the
/// conditions' multipliers ([`policy_regression`]), then the policy step on it
/// ([`policy_update`]). Returns the policy loss.
fn badmm_policy_update<E: Environment, L: PolicyLearner>(
    problem: &Problem<E>,
    conditions: &[ConditionState],
    learner: &mut L,
    data: &IterationData<E::Report>,
    controllers: &[LinearGaussianController],
    inner: usize,
) -> Result<f64, L::Error> {
    let settings = problem.settings;
    let policy_samples: Vec<&[Sample]> = data
        .rollouts
        .iter()
        .map(|r| r.policy_samples.as_slice())
        .collect();
    let batch = policy_regression(conditions, controllers, &data.samples(), &policy_samples);
    policy_update(
        learner,
        &batch,
        &settings.policy,
        settings.seed,
        data.iteration,
        inner,
    )
}

/// The policy-shuffle index of MDGPS's S-step (the second index of [`Stream::PolicyShuffle`]
/// seeds, BADMM's inner iteration).
///
/// [`Stream::PolicyShuffle`]: crate::seeds::Stream::PolicyShuffle
const S_STEP: usize = 0;
/// The policy-shuffle index of MDGPS's first-iteration S-step onto the initial controllers.
const CATCH_UP: usize = 1;

/// Step 4 under MDGPS (docs/design.md 4.8; the reference's `AlgorithmMDGPS.iteration` after
/// its dynamics fit): at the first iteration an S-step onto the controllers that sampled (the
/// policy catches up with the initial controllers); the policy's linearisation around the
/// samples; the step-size update (from the second iteration on); the C-step, the
/// KL-constrained LQG anchored at the linearisation; the S-step onto the new controllers.
fn mdgps_steps<E: Environment, L: PolicyLearner>(
    problem: &Problem<E>,
    conditions: &mut [ConditionState],
    learner: &mut L,
    data: &IterationData<E::Report>,
    mdgps: &MdgpsSettings,
    seconds: &mut Timings,
    progress: &mut impl FnMut(Phase),
) -> Result<StepsResult, IterationError<E, L>> {
    let (settings, iteration, models) = (problem.settings, data.iteration, data.models);
    let samples = data.samples();
    if iteration == 0 {
        progress(Phase::Policy);
        s_step(
            problem,
            conditions,
            learner,
            data,
            data.anchors,
            CATCH_UP,
            seconds,
        )?;
    }
    let clock = Instant::now();
    let covariance = policy_covariance(learner.policy(), problem.environment.horizon());
    let seeds = (settings.seed, iteration, 0);
    let policy = linearise_policy(conditions, learner, models, &samples, &covariance, seeds)?;
    seconds.policy_linearisation += clock.elapsed().as_secs_f64();
    let trajectory = &settings.trajectory;
    update_step_sizes_mdgps(
        conditions,
        models,
        data.costs,
        &policy,
        trajectory,
        mdgps.step_rule,
    )?;
    progress(Phase::TrajectoryOptimisation);
    let clock = Instant::now();
    let region = TrustRegion::PolicyLinearisation { policy: &policy };
    let updates = update_controllers(conditions, &region, models, data.costs, trajectory)?;
    seconds.trajectory_optimisation += clock.elapsed().as_secs_f64();
    let controllers: Vec<_> = updates.iter().map(|u| u.controller.clone()).collect();
    progress(Phase::Policy);
    let policy_loss = s_step(
        problem,
        conditions,
        learner,
        data,
        &controllers,
        S_STEP,
        seconds,
    )?;
    let policy_kl = policy_controller_kl(learner, &controllers, models, &samples)?;
    Ok(StepsResult {
        updates,
        policy,
        policy_kl,
        policy_loss: Some(policy_loss),
    })
}

/// MDGPS's S-step: one policy update onto `controllers`' mean actions at every condition's
/// samples ([`supervised_regression`]), its minibatches shuffled by (iteration, `index`).
/// Returns the loss.
fn s_step<E: Environment, L: PolicyLearner>(
    problem: &Problem<E>,
    conditions: &[ConditionState],
    learner: &mut L,
    data: &IterationData<E::Report>,
    controllers: &[LinearGaussianController],
    index: usize,
    seconds: &mut Timings,
) -> Result<f64, IterationError<E, L>> {
    let clock = Instant::now();
    let batch = supervised_regression(conditions, controllers, &data.samples());
    let (seed, policy) = (problem.settings.seed, &problem.settings.policy);
    let loss = policy_update(learner, &batch, policy, seed, data.iteration, index);
    seconds.policy_training += clock.elapsed().as_secs_f64();
    loss.map_err(GpsError::Learner)
}

/// Each condition's mean per-step sample estimate of KL(controller ‖ policy) after MDGPS's
/// S-step (what BADMM logs after its last dual step), for the log.
fn policy_controller_kl<E, L: PolicyLearner>(
    learner: &L,
    controllers: &[LinearGaussianController],
    models: &[ConditionModel],
    samples: &[&[Sample]],
) -> Result<Vec<f64>, GpsError<E, L::Error>>
where
    E: std::error::Error + 'static,
{
    let horizon = models.first().map_or(0, |m| m.batch.horizon());
    let covariance = policy_covariance(learner.policy(), horizon);
    let kl_of = |c: usize| {
        let means = policy_means(learner.policy(), samples[c]);
        let (n, states) = (models[c].batch.count(), models[c].batch.states());
        let kl = sample_policy_kl(&controllers[c], n, states, &means, &covariance)
            .map_err(numerics("policy KL"))?;
        Ok(kl.iter().sum::<f64>() / kl.len() as f64)
    };
    (0..controllers.len()).map(kl_of).collect()
}

/// The new controllers sample next; each condition remembers this iteration for the next
/// step-size update.
fn advance(
    conditions: &mut [ConditionState],
    anchors: Vec<LinearGaussianController>,
    models: &[ConditionModel],
    costs: &[ConditionCost],
    steps: &StepsResult,
) {
    for (c, (cond, anchor)) in conditions.iter_mut().zip(anchors).enumerate() {
        let update = &steps.updates[c];
        cond.previous = Some(PreviousIteration {
            controller: anchor,
            dynamics: models[c].dynamics.clone(),
            initial_mean: models[c].initial_mean.clone(),
            initial_covariance: models[c].initial_covariance.clone(),
            cost: costs[c].cost.clone(),
            policy_linearisation: steps.policy[c].linearisation.clone(),
            policy_weight: cond.duals.policy_weight.clone(),
            // The step actually taken: none when the update was rejected.
            update_kl: if update.rejection.is_some() {
                0.0
            } else {
                update.kl
            },
            mean_cost: costs[c].mean_cost,
        });
        cond.controller = update.controller.clone();
    }
}

/// The iteration's report per condition.
fn outcome<R>(
    conditions: &[ConditionState],
    rollouts: Vec<ConditionRollouts<R>>,
    costs: Vec<ConditionCost>,
    steps: StepsResult,
    seconds: Timings,
) -> IterationOutcome<R> {
    let per_condition = rollouts
        .into_iter()
        .zip(costs)
        .zip(&steps.updates)
        .zip(&steps.policy_kl)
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
        policy_loss: steps.policy_loss,
        seconds,
    }
}
