//! The trajectory step (docs/design.md 4.4, 4.5, 4.8): every condition's controller by
//! KL-constrained LQG, KL(p_new ‖ p_anchor) ≤ ε, ε = base_kl_step · step multiplier · T, with
//! η found by dual gradient descent. BADMM anchors it at the sampling controller and augments
//! the LfD cost with the policy's linearisation and the multipliers; MDGPS's C-step anchors
//! it, and its augmentation, at the policy's linearisation ([`TrustRegion`]).

use lfd_core::badmm::BadmmDuals;
use lfd_core::lqg::{
    dual_gradient_descent, BadmmAugmentation, CostAugmentation, DualSettings, TrajOptAugmentation,
};
use lfd_core::{LfdError, LinearGaussianController, QuadraticCost};
use rayon::prelude::*;

use crate::condition::ConditionState;
use crate::demo_selection::ConditionCost;
use crate::dynamics::ConditionModel;
use crate::error::{numerics, GpsError};
use crate::outcome::{rejection_of, UpdateRejection};
use crate::policy_step::PolicyAround;
use crate::settings::TrajectorySettings;

/// What each condition's update is anchored at: the controller its KL bound is to (which a
/// rejected update falls back to, the η → ∞ limit of the update), and how the cost is
/// augmented. Only these, per condition, reach the trajectory optimiser.
pub enum TrustRegion<'a> {
    /// BADMM (4.5): the KL to the sampling controllers `anchors`; the cost shifted by the
    /// multipliers, plus η times the KL to the anchor and ν_t times that to the policy
    /// linearisation, over η + ν_t + me.
    Badmm {
        anchors: &'a [LinearGaussianController],
        policy: &'a [PolicyAround],
    },
    /// MDGPS's C-step (4.8, the reference's `AlgorithmMDGPS.compute_costs`): the KL to the
    /// policy's linearisation π̂, and C̃ = (C + η M^π)/(η + me), c̃ = (c + η v^π)/(η + me).
    PolicyLinearisation { policy: &'a [PolicyAround] },
}

impl TrustRegion<'_> {
    /// The controller condition c's KL bound is to.
    pub fn anchor(&self, c: usize) -> &LinearGaussianController {
        match self {
            TrustRegion::Badmm { anchors, .. } => &anchors[c],
            TrustRegion::PolicyLinearisation { policy } => &policy[c].linearisation,
        }
    }

    /// Condition c's augmented cost for the η search.
    fn augmentation<'c>(
        &'c self,
        c: usize,
        cost: &'c QuadraticCost,
        duals: &BadmmDuals,
        max_entropy_weight: f64,
    ) -> Result<Box<dyn CostAugmentation + 'c>, LfdError> {
        Ok(match self {
            TrustRegion::Badmm { anchors, policy } => Box::new(BadmmAugmentation::new(
                cost,
                &anchors[c],
                &policy[c].linearisation,
                duals,
                max_entropy_weight,
            )?),
            TrustRegion::PolicyLinearisation { policy } => Box::new(TrajOptAugmentation::new(
                cost,
                &policy[c].linearisation,
                max_entropy_weight,
            )?),
        })
    }
}

/// One condition's controller update.
pub struct ControllerUpdate {
    /// The new controller: the η search's result, or the trust region's anchor when the
    /// update is rejected.
    pub controller: LinearGaussianController,
    /// KL of the update to the anchor (0 without a result).
    pub kl: f64,
    /// ε.
    pub kl_budget: f64,
    pub rejection: Option<UpdateRejection>,
}

/// Updates every condition's controller within `region`, in parallel; η of each condition
/// becomes the search's result. A rejected update falls back to the region's anchor (not an
/// earlier inner iteration's result); without a result η keeps its value.
pub fn update_controllers<E, L>(
    conditions: &mut [ConditionState],
    region: &TrustRegion,
    models: &[ConditionModel],
    costs: &[ConditionCost],
    settings: &TrajectorySettings,
) -> Result<Vec<ControllerUpdate>, GpsError<E, L>>
where
    E: std::error::Error + 'static,
    L: std::error::Error + 'static,
{
    let dual_settings = |cond: &ConditionState| DualSettings {
        initial_kl_multiplier: cond.kl_multiplier,
        base_kl_step: settings.base_kl_step,
        step_mult: cond.step_multiplier,
        ..DualSettings::default()
    };
    let results: Vec<_> = (0..conditions.len())
        .into_par_iter()
        .map(|c| {
            let cond = &conditions[c];
            let me = settings.max_entropy_weight;
            let augmentation = region.augmentation(c, &costs[c].cost, &cond.duals, me)?;
            let model = &models[c];
            let (x0, s0) = (&model.initial_mean, &model.initial_covariance);
            let settings = dual_settings(cond);
            dual_gradient_descent(
                &model.dynamics,
                x0,
                s0,
                augmentation.as_ref(),
                region.anchor(c),
                &settings,
                cond.condition,
            )
        })
        .collect();
    let mut updates = Vec::with_capacity(results.len());
    for (c, (cond, result)) in conditions.iter_mut().zip(results).enumerate() {
        let anchor = region.anchor(c);
        let rejection = rejection_of(&result).map_err(|source| {
            numerics(format!(
                "trajectory optimisation of condition {}",
                cond.name
            ))(source.clone())
        })?;
        updates.push(match result {
            Ok(result) => {
                cond.kl_multiplier = result.kl_multiplier;
                ControllerUpdate {
                    controller: match rejection {
                        None => result.controller,
                        Some(_) => anchor.clone(),
                    },
                    kl: result.kl_divergence,
                    kl_budget: result.kl_step,
                    rejection,
                }
            }
            Err(_) => ControllerUpdate {
                controller: anchor.clone(),
                kl: 0.0,
                kl_budget: dual_settings(cond).kl_budget(anchor.horizon()),
                rejection,
            },
        });
    }
    Ok(updates)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::*;

    const T: usize = 5;
    /// x' = x + u + w, w ~ N(0, 0.01).
    const SYSTEM: Scalar = Scalar {
        a: 1.0,
        b: 1.0,
        f: 0.0,
        noise: 0.01,
    };
    const X0: (f64, f64) = (0.0, 0.01);
    /// ½ 10 (x - 1)² + ½ 0.01 u²: the cost pulls far beyond any small trust region.
    const COST: (f64, f64, f64) = (10.0, 1.0, 0.01);

    fn problem() -> (Vec<ConditionModel>, Vec<ConditionCost>) {
        let models = vec![model(SYSTEM.dynamics(T), X0, &[vec![0.0; T], vec![0.0; T]])];
        let costs = vec![condition_cost(
            tracking_cost(T, COST.0, COST.1, COST.2),
            0.0,
        )];
        (models, costs)
    }

    fn policy_around(linearisation: LinearGaussianController) -> Vec<PolicyAround> {
        vec![PolicyAround {
            linearisation,
            means: vec![0.0; 2 * T],
        }]
    }

    /// The η search's KL constraint KL(p_new ‖ p_anchor) ≤ ε binds: with ν_t = 0 (and λ = 0)
    /// BADMM's augmented cost is (C + η M_anchor)/η, so the update is the KL-constrained LQG
    /// towards the cost with the sampling controller as the anchor. Its reported KL must be
    /// the trajectory KL Σ_t E_{p_new}[KL(new(u|x) ‖ anchor(u|x))] (computed here by the scalar
    /// forward recursion), within the search's 10% of ε = base_kl_step · step multiplier · T,
    /// the new controller must cost less than the anchor, and a trust region twice as large
    /// (step multiplier 2) must give twice the KL and a cost at least as low.
    #[test]
    fn a_badmm_update_spends_its_kl_budget_to_the_sampling_controller_and_lowers_the_cost() {
        let (models, costs) = problem();
        let anchor = open_loop(T, 0.0, 0.1);
        let anchors = vec![anchor.clone()];
        let policy = policy_around(open_loop(T, 0.5, 0.2));
        let settings = trajectory_settings(0.05);
        let mut costs_by_multiplier = Vec::new();
        for multiplier in [1.0, 2.0] {
            let mut conditions = vec![condition(0, anchor.clone(), 0.0)];
            conditions[0].step_multiplier = multiplier;
            let region = TrustRegion::Badmm {
                anchors: &anchors,
                policy: &policy,
            };
            let updates = update_controllers::<NoError, NoError>(
                &mut conditions,
                &region,
                &models,
                &costs,
                &settings,
            )
            .unwrap();
            let update = &updates[0];
            let budget = 0.05 * multiplier * T as f64;
            assert_close(update.kl_budget, budget, 1e-12, "ε");
            assert_eq!(update.rejection, None);
            let kl = SYSTEM.trajectory_kl(&update.controller, &anchor, X0);
            assert_close(update.kl, kl, 1e-9, "reported KL vs the scalar recursion's");
            assert!(
                (kl - budget).abs() <= 0.1 * budget,
                "KL {kl} outside 10% of ε = {budget}"
            );
            let before = SYSTEM.expected_cost(&anchor, X0, COST);
            let after = SYSTEM.expected_cost(&update.controller, X0, COST);
            assert!(after < before, "expected cost {before} -> {after}");
            assert!(conditions[0].kl_multiplier != 1.0 && conditions[0].kl_multiplier > 0.0);
            costs_by_multiplier.push(after);
        }
        assert!(
            costs_by_multiplier[1] <= costs_by_multiplier[0],
            "a larger trust region cost more: {costs_by_multiplier:?}"
        );
    }

    /// MDGPS's C-step bounds the KL to the policy's linearisation π̂, not to the controller
    /// that sampled: KL(p_new ‖ π̂) ≈ ε, while the sampling controller, far from π̂ (u = -1
    /// against 0.2), lies far outside that trust region.
    #[test]
    fn the_c_step_is_bounded_by_its_kl_to_the_policy_linearisation() {
        let (models, costs) = problem();
        let sampler = open_loop(T, -1.0, 0.1);
        let linearisation = open_loop(T, 0.2, 0.05);
        let policy = policy_around(linearisation.clone());
        let mut conditions = vec![condition(0, sampler.clone(), 0.0)];
        let region = TrustRegion::PolicyLinearisation { policy: &policy };
        assert_eq!(region.anchor(0), &linearisation);
        let settings = trajectory_settings(0.05);
        let updates = update_controllers::<NoError, NoError>(
            &mut conditions,
            &region,
            &models,
            &costs,
            &settings,
        )
        .unwrap();
        let update = &updates[0];
        assert_eq!(update.rejection, None);
        let to_policy = SYSTEM.trajectory_kl(&update.controller, &linearisation, X0);
        assert_close(update.kl, to_policy, 1e-9, "reported KL vs KL to π̂");
        assert!((to_policy - update.kl_budget).abs() <= 0.1 * update.kl_budget);
        let to_sampler = SYSTEM.trajectory_kl(&update.controller, &sampler, X0);
        assert!(
            to_sampler > 10.0 * update.kl_budget,
            "KL to the sampling controller {to_sampler} is within the trust region"
        );
    }

    /// When no η up to the backward pass's limit makes Q_uu positive definite (here a cost
    /// with a hugely negative action curvature, -1e18, against the anchor's precision 10), the
    /// update is rejected: the condition keeps the anchor (the η → ∞ limit of the update),
    /// reports KL 0 against the budget ε, and η keeps the value the search started from.
    #[test]
    fn an_update_without_a_positive_definite_q_uu_keeps_the_anchor_and_eta() {
        let (models, _) = problem();
        let costs = vec![condition_cost(tracking_cost(T, 10.0, 1.0, -1e18), 0.0)];
        let anchor = open_loop(T, 0.0, 0.1);
        let anchors = vec![anchor.clone()];
        let policy = policy_around(open_loop(T, 0.0, 0.1));
        let mut conditions = vec![condition(0, anchor.clone(), 0.0)];
        conditions[0].kl_multiplier = 3.0;
        let region = TrustRegion::Badmm {
            anchors: &anchors,
            policy: &policy,
        };
        let settings = trajectory_settings(0.05);
        let updates = update_controllers::<NoError, NoError>(
            &mut conditions,
            &region,
            &models,
            &costs,
            &settings,
        )
        .unwrap();
        let update = &updates[0];
        assert_eq!(
            update.rejection,
            Some(UpdateRejection::QuuNotPositiveDefinite)
        );
        assert_eq!(update.controller, anchor);
        assert_eq!(update.kl, 0.0);
        assert_close(update.kl_budget, 0.05 * T as f64, 1e-12, "ε");
        assert_eq!(conditions[0].kl_multiplier, 3.0);
    }
}
