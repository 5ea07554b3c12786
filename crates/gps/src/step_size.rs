//! The step-size update (docs/design.md 4.5, 4.8): the KL bound ε of each condition's next
//! controller update grows or shrinks with how well the last update's predicted improvement
//! matched the actual one: of the BADMM objective per condition ([`update_step_sizes`]), or
//! under MDGPS of the expected cost, averaged over the conditions
//! ([`update_step_sizes_mdgps`]).

use lfd_core::badmm::{
    laplace_cost, laplace_objective, laplace_policy_kl, ObjectiveEstimates, StepSizeRule,
};
use lfd_core::lqg::forward_pass;
use lfd_core::mdgps::{laplace_total_cost, next_step_mult, step_ratio, CostEstimates, StepRule};
use lfd_core::{LfdError, LinearDynamics, LinearGaussianController, QuadraticCost};

use crate::condition::ConditionState;
use crate::demo_selection::ConditionCost;
use crate::dynamics::ConditionModel;
use crate::error::{numerics, GpsError};
use crate::policy_step::PolicyAround;
use crate::settings::TrajectorySettings;

/// The model an objective is estimated under: dynamics, x_0's Gaussian, cost, the policy's
/// linearisation and the policy weights ν_t.
struct Estimate<'a> {
    dynamics: &'a LinearDynamics,
    x0: (&'a [f64], &'a [f64]),
    cost: &'a QuadraticCost,
    policy_linearisation: &'a LinearGaussianController,
    policy_weight: &'a [f64],
}

impl Estimate<'_> {
    /// J = Σ_t E[ℓ_t] + Σ_t ν_t KL_t under the controller's Laplace (forward-pass) marginals.
    fn objective(&self, controller: &LinearGaussianController) -> Result<f64, LfdError> {
        let marginals = forward_pass(controller, self.dynamics, self.x0.0, self.x0.1)?;
        let cost_t = laplace_cost(&marginals, self.cost)?;
        let kl_t = laplace_policy_kl(&marginals, controller, self.policy_linearisation)?;
        laplace_objective(&cost_t, &kl_t, self.policy_weight)
    }
}

/// Updates every condition's step multiplier from the previous iteration's estimates
/// (conditions in their first iteration keep theirs): the previous controller under the
/// previous model, the current controller under the previous model (predicted), and the
/// current controller under this iteration's model (actual).
pub fn update_step_sizes<E, L>(
    conditions: &mut [ConditionState],
    models: &[ConditionModel],
    costs: &[ConditionCost],
    policy: &[PolicyAround],
    settings: &TrajectorySettings,
) -> Result<(), GpsError<E, L>>
where
    E: std::error::Error + 'static,
    L: std::error::Error + 'static,
{
    let rule = StepSizeRule {
        base_kl_step: settings.base_kl_step,
        min_step_mult: settings.min_step_multiplier,
        max_step_mult: settings.max_step_multiplier,
    };
    for (c, cond) in conditions.iter_mut().enumerate() {
        let Some(prev) = &cond.previous else {
            continue;
        };
        let before = Estimate {
            dynamics: &prev.dynamics,
            x0: (&prev.initial_mean, &prev.initial_covariance),
            cost: &prev.cost,
            policy_linearisation: &prev.policy_linearisation,
            policy_weight: &prev.policy_weight,
        };
        let now = Estimate {
            dynamics: &models[c].dynamics,
            x0: (&models[c].initial_mean, &models[c].initial_covariance),
            cost: &costs[c].cost,
            policy_linearisation: &policy[c].linearisation,
            policy_weight: &cond.duals.policy_weight,
        };
        let previous = before.objective(&prev.controller);
        let predicted_new = before.objective(&cond.controller);
        let actual_new = now.objective(&cond.controller);
        let estimates = ObjectiveEstimates {
            previous: previous.map_err(numerics("step size"))?,
            predicted_new: predicted_new.map_err(numerics("step size"))?,
            actual_new: actual_new.map_err(numerics("step size"))?,
        };
        let horizon = cond.controller.horizon();
        cond.step_multiplier = rule
            .next_step_mult(cond.step_multiplier, prev.update_kl, horizon, estimates)
            .map_err(numerics("step size"))?;
    }
    Ok(())
}

/// MDGPS's step-size update (the reference's `AlgorithmMDGPS._stepadjust`; lfd-core
/// [`lfd_core::mdgps`]): per condition the Laplace cost of the previous policy linearisation
/// and of the previous C-step's controller (the current controller) under the previous
/// model, and of the current linearisation `policy[c]` under this iteration's; with the
/// samples' mean costs, averaged over the conditions into one ratio r that scales every
/// condition's multiplier. Nothing changes before every condition has a previous iteration.
pub fn update_step_sizes_mdgps<E, L>(
    conditions: &mut [ConditionState],
    models: &[ConditionModel],
    costs: &[ConditionCost],
    policy: &[PolicyAround],
    settings: &TrajectorySettings,
    rule: StepRule,
) -> Result<(), GpsError<E, L>>
where
    E: std::error::Error + 'static,
    L: std::error::Error + 'static,
{
    let mut estimates = Vec::with_capacity(conditions.len());
    for (c, cond) in conditions.iter().enumerate() {
        let Some(prev) = &cond.previous else {
            return Ok(());
        };
        let (x0, s0) = (&prev.initial_mean, &prev.initial_covariance);
        let before = |p: &LinearGaussianController| {
            laplace_total_cost(p, &prev.dynamics, x0, s0, &prev.cost)
        };
        let (model, cost) = (&models[c], &costs[c].cost);
        let (x0, s0) = (&model.initial_mean, &model.initial_covariance);
        let now = laplace_total_cost(&policy[c].linearisation, &model.dynamics, x0, s0, cost);
        let context = || format!("step size of condition {}", cond.name);
        estimates.push(CostEstimates {
            previous_laplace: before(&prev.policy_linearisation).map_err(numerics(context()))?,
            previous_mc: prev.mean_cost,
            predicted: before(&cond.controller).map_err(numerics(context()))?,
            current_laplace: now.map_err(numerics(context()))?,
            current_mc: costs[c].mean_cost,
        });
    }
    let ratio = step_ratio(&estimates, rule).map_err(numerics("step size"))?;
    for cond in conditions {
        cond.step_multiplier = next_step_mult(
            ratio,
            cond.step_multiplier,
            settings.min_step_multiplier,
            settings.max_step_multiplier,
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::condition::PreviousIteration;
    use crate::test_support::*;
    use lfd_core::mdgps::StepRule;

    const T: usize = 3;
    const X0: (f64, f64) = (0.0, 0.01);
    /// ½ (x - 1)² + ½ 0.1 u².
    const COST: (f64, f64, f64) = (1.0, 1.0, 0.1);
    const BASE_KL_STEP: f64 = 0.2;

    /// The model of one iteration: dynamics, cost, the policy's linearisation and ν_t.
    #[derive(Clone)]
    struct Model {
        system: Scalar,
        cost: (f64, f64, f64),
        linearisation: LinearGaussianController,
        policy_weight: Vec<f64>,
        mean_cost: f64,
    }

    impl Model {
        fn new(system: Scalar) -> Model {
            Model {
                system,
                cost: COST,
                linearisation: open_loop(T, 0.1, 0.2),
                policy_weight: vec![0.0; T],
                mean_cost: 0.0,
            }
        }

        /// J = Σ_t E[ℓ_t] + Σ_t ν_t E[KL(controller(u|x) ‖ π̂(u|x))] under the controller's
        /// own marginals, by the scalar recursion.
        fn objective(&self, controller: &LinearGaussianController) -> f64 {
            let cost = self.system.expected_cost(controller, X0, self.cost);
            let kl: f64 = self
                .system
                .marginals(controller, X0)
                .iter()
                .enumerate()
                .map(|(t, &m)| {
                    self.policy_weight[t] * conditional_kl(controller, &self.linearisation, t, m)
                })
                .sum();
            cost + kl
        }

        /// Σ_t E[ℓ_t] alone (MDGPS's Laplace estimate).
        fn cost(&self, controller: &LinearGaussianController) -> f64 {
            self.system.expected_cost(controller, X0, self.cost)
        }

        fn condition_model(&self) -> ConditionModel {
            model(self.system.dynamics(T), X0, &[vec![0.0; T], vec![0.0; T]])
        }

        fn condition_cost(&self) -> ConditionCost {
            let (q, target, r) = self.cost;
            condition_cost(tracking_cost(T, q, target, r), self.mean_cost)
        }

        fn policy(&self) -> PolicyAround {
            PolicyAround {
                linearisation: self.linearisation.clone(),
                means: vec![0.0; 2 * T],
            }
        }
    }

    /// A condition whose previous iteration sampled with `previous` under `before`, whose
    /// update (KL `update_kl`) gave `current`, which sampled this iteration under `now`.
    fn condition_after(
        previous: &LinearGaussianController,
        current: &LinearGaussianController,
        update_kl: f64,
        before: &Model,
        now: &Model,
    ) -> ConditionState {
        let mut cond = condition(0, current.clone(), 0.0);
        let (q, target, r) = before.cost;
        cond.previous = Some(PreviousIteration {
            controller: previous.clone(),
            dynamics: before.system.dynamics(T),
            initial_mean: vec![X0.0],
            initial_covariance: vec![X0.1],
            cost: tracking_cost(T, q, target, r),
            policy_linearisation: before.linearisation.clone(),
            policy_weight: before.policy_weight.clone(),
            update_kl,
            mean_cost: before.mean_cost,
        });
        cond.duals.policy_weight = now.policy_weight.clone();
        cond
    }

    /// BADMM's rule for one condition: the new multiplier.
    fn badmm_step(cond: ConditionState, now: &Model) -> f64 {
        let mut conditions = vec![cond];
        update_step_sizes::<NoError, NoError>(
            &mut conditions,
            &[now.condition_model()],
            &[now.condition_cost()],
            &[now.policy()],
            &trajectory_settings(BASE_KL_STEP),
        )
        .unwrap();
        conditions[0].step_multiplier
    }

    const SYSTEM: Scalar = Scalar {
        a: 1.0,
        b: 1.0,
        f: 0.0,
        noise: 0.01,
    };

    /// The previous controller (u = 0) and its update (u = 0.3, towards the target), which took
    /// the full step: KL = ε_base · T at multiplier 1.
    fn controllers() -> (LinearGaussianController, LinearGaussianController, f64) {
        (
            open_loop(T, 0.0, 0.1),
            open_loop(T, 0.3, 0.1),
            BASE_KL_STEP * T as f64,
        )
    }

    /// The cases of BADMM's rule whose answer needs no arithmetic, r = clamp(predicted /
    /// (2 max(1e-4, predicted − actual)), 0.1, 5), s ← clamp(r s, 0.01, 10):
    /// - the model did not change, so actual = predicted > 0 and r = 5: s = 1 → 5;
    /// - the same, after a rejected update (KL 0): s is first lowered to the step actually
    ///   taken, max(KL/(ε_base T), s_min) = 0.01, then 0.01 → 0.05;
    /// - the new fit says the update made things far worse (a drift of -1 per step): predicted
    ///   − actual ≫ predicted, r clamps at 0.1: s = 1 → 0.1;
    /// - a condition without a previous iteration keeps its multiplier.
    #[test]
    fn the_badmm_multiplier_grows_when_the_model_held_and_shrinks_when_it_failed() {
        let (previous, current, full_step) = controllers();
        let before = Model::new(SYSTEM);
        let same = condition_after(&previous, &current, full_step, &before, &before);
        assert_close(badmm_step(same, &before), 5.0, 1e-12, "model held");
        let rejected = condition_after(&previous, &current, 0.0, &before, &before);
        assert_close(
            badmm_step(rejected, &before),
            0.05,
            1e-12,
            "after a rejection",
        );
        let worse = Model::new(Scalar { f: -1.0, ..SYSTEM });
        assert!(worse.objective(&current) > before.objective(&previous) + 1.0);
        let failed = condition_after(&previous, &current, full_step, &before, &worse);
        assert_close(badmm_step(failed, &worse), 0.1, 1e-12, "model failed");
        let mut first = condition(0, current.clone(), 0.0);
        first.step_multiplier = 0.7;
        assert_eq!(badmm_step(first, &before), 0.7);
    }

    /// The estimates go where the rule needs them: J_prev of the previous controller and
    /// J_pred of the current one under the previous dynamics, cost, linearisation and ν;
    /// J_act of the current one under this iteration's. Here every one of those differs
    /// between the iterations (dynamics a = 0.95 against 1, another linearisation, ν 1 against
    /// 0.5), so a swap changes the answer, computed here from the scalar recursion.
    #[test]
    fn the_badmm_rule_compares_the_previous_model_with_this_iterations() {
        let (previous, current, _) = controllers();
        let before = Model {
            policy_weight: vec![0.5; T],
            ..Model::new(SYSTEM)
        };
        let now = Model {
            linearisation: scalar_controller(&[0.2; T], &[-0.1; T], &[0.15; T]),
            policy_weight: vec![1.0; T],
            ..Model::new(Scalar { a: 0.95, ..SYSTEM })
        };
        let (j_prev, j_pred, j_act) = (
            before.objective(&previous),
            before.objective(&current),
            now.objective(&current),
        );
        let (predicted, actual) = (j_prev - j_pred, j_prev - j_act);
        // Half the full step was taken: s = 2 is lowered to 0.5 first.
        let (s, kl) = (2.0, 0.5 * BASE_KL_STEP * T as f64);
        let ratio = (predicted / (2.0 * (predicted - actual).max(1e-4))).clamp(0.1, 5.0);
        assert!(
            ratio > 0.1 && ratio < 5.0,
            "a case inside the clamp: r = {ratio}"
        );
        let mut cond = condition_after(&previous, &current, kl, &before, &now);
        cond.step_multiplier = s;
        assert_close(badmm_step(cond, &now), ratio * 0.5, 1e-9, "s");
    }

    fn mdgps_step(conditions: &mut [ConditionState], now: &[Model], rule: StepRule) {
        let models: Vec<_> = now.iter().map(Model::condition_model).collect();
        let costs: Vec<_> = now.iter().map(Model::condition_cost).collect();
        let policy: Vec<_> = now.iter().map(Model::policy).collect();
        let settings = trajectory_settings(BASE_KL_STEP);
        update_step_sizes_mdgps::<NoError, NoError>(
            conditions, &models, &costs, &policy, &settings, rule,
        )
        .unwrap();
    }

    /// MDGPS's rule (the reference's `AlgorithmMDGPS._stepadjust`): per condition the expected
    /// costs L(π̂_prev, model_prev), L(p, model_prev) of the controller p the previous C-step
    /// made, and L(π̂_cur, model_cur), averaged over the conditions (or with `mc` the samples'
    /// mean costs for the first and last), give predicted = prev − L(p), actual = prev − cur
    /// and one ratio r that scales every condition's multiplier, s ← max(min(r s, 10), 0.01),
    /// without BADMM's lowering to the KL taken (the updates here report KL 0).
    #[test]
    fn mdgps_scales_every_multiplier_by_one_ratio_of_averaged_costs() {
        let (previous, current, _) = controllers();
        let before = [
            Model {
                linearisation: open_loop(T, 0.05, 0.2),
                mean_cost: 4.0,
                ..Model::new(SYSTEM)
            },
            Model {
                linearisation: open_loop(T, -0.1, 0.2),
                mean_cost: 5.0,
                ..Model::new(Scalar { a: 0.9, ..SYSTEM })
            },
        ];
        let now = [
            Model {
                linearisation: open_loop(T, 0.2, 0.2),
                mean_cost: 2.5,
                ..Model::new(Scalar { a: 0.97, ..SYSTEM })
            },
            Model {
                linearisation: open_loop(T, 0.25, 0.2),
                mean_cost: 3.0,
                ..Model::new(SYSTEM)
            },
        ];
        let mean = |f: &dyn Fn(usize) -> f64| (f(0) + f(1)) / 2.0;
        let prev_laplace = mean(&|c| before[c].cost(&before[c].linearisation));
        let predicted_cost = mean(&|c| before[c].cost(&current));
        let cur_laplace = mean(&|c| now[c].cost(&now[c].linearisation));
        let (prev_mc, cur_mc) = (mean(&|c| before[c].mean_cost), mean(&|c| now[c].mean_cost));
        let ratio = |previous: f64, current: f64| {
            let (predicted, actual) = (previous - predicted_cost, previous - current);
            (predicted / (2.0 * (predicted - actual).max(1e-4))).clamp(0.1, 5.0)
        };
        for (rule, r) in [
            (StepRule::Laplace, ratio(prev_laplace, cur_laplace)),
            (StepRule::MonteCarlo, ratio(prev_mc, cur_mc)),
        ] {
            assert!(
                r > 0.1 && r < 5.0,
                "{rule:?}: a case inside the clamp: r = {r}"
            );
            let mut conditions: Vec<ConditionState> = (0..2)
                .map(|c| condition_after(&previous, &current, 0.0, &before[c], &now[c]))
                .collect();
            conditions[1].step_multiplier = 0.5;
            mdgps_step(&mut conditions, &now, rule);
            assert_close(conditions[0].step_multiplier, r, 1e-9, "condition 0");
            assert_close(conditions[1].step_multiplier, 0.5 * r, 1e-9, "condition 1");
        }
    }

    /// MDGPS steps all conditions or none: while one of them has no previous iteration, no
    /// multiplier moves; and the bounds apply after the ratio (5 · 3 → 10).
    #[test]
    fn mdgps_waits_for_every_condition_and_clamps_the_product() {
        let (previous, current, _) = controllers();
        let model = Model::new(SYSTEM);
        let mut conditions = vec![
            condition_after(&previous, &current, 0.0, &model, &model),
            condition(1, current.clone(), 0.0),
        ];
        conditions[0].step_multiplier = 3.0;
        mdgps_step(
            &mut conditions,
            &[model.clone(), model.clone()],
            StepRule::Laplace,
        );
        assert_eq!(conditions[0].step_multiplier, 3.0);
        assert_eq!(conditions[1].step_multiplier, 1.0);
        // Both with a previous iteration, the model unchanged, the policy before where the
        // previous controller was and now where the C-step's controller is: actual =
        // predicted > 0, so r = 5.
        let now = Model {
            linearisation: current.clone(),
            ..model.clone()
        };
        let before = Model {
            linearisation: previous.clone(),
            ..model
        };
        let mut conditions: Vec<ConditionState> = (0..2)
            .map(|_| condition_after(&previous, &current, 0.0, &before, &now))
            .collect();
        conditions[0].step_multiplier = 3.0;
        mdgps_step(&mut conditions, &[now.clone(), now], StepRule::Laplace);
        assert_close(
            conditions[0].step_multiplier,
            10.0,
            1e-12,
            "clamped at s_max",
        );
        assert_close(conditions[1].step_multiplier, 5.0, 1e-12, "r = 5");
    }
}
