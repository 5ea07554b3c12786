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
