//! BADMM's trajectory step (docs/design.md 4.4, 4.5): every condition's controller by
//! KL-constrained LQG on the LfD cost augmented with the policy's linearisation and the
//! multipliers, KL(p_new ‖ p_sampling) ≤ ε, ε = base_kl_step · step multiplier · T, with
//! η found by dual gradient descent.

use lfd_core::lqg::{dual_gradient_descent, BadmmAugmentation, DualSettings};
use lfd_core::LinearGaussianController;
use rayon::prelude::*;

use crate::condition::ConditionState;
use crate::demo_selection::ConditionCost;
use crate::dynamics::ConditionModel;
use crate::error::{numerics, GpsError};
use crate::outcome::{rejection_of, UpdateRejection};
use crate::policy_step::PolicyAround;
use crate::settings::TrajectorySettings;

/// One condition's controller update.
pub struct ControllerUpdate {
    /// The new controller: the η search's result, or the sampling controller (the trust
    /// region's anchor) when the update is rejected.
    pub controller: LinearGaussianController,
    /// KL of the update to the anchor (0 without a result).
    pub kl: f64,
    /// ε.
    pub kl_budget: f64,
    pub rejection: Option<UpdateRejection>,
}

/// Updates every condition's controller from its sampling controller `anchors[c]`, in
/// parallel; η of each condition becomes the search's result. A rejected update falls back
/// to the anchor (not an earlier inner iteration's result); without a result η keeps its
/// value.
pub fn update_controllers<E, L>(
    conditions: &mut [ConditionState],
    anchors: &[LinearGaussianController],
    models: &[ConditionModel],
    costs: &[ConditionCost],
    policy: &[PolicyAround],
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
            let augmentation = BadmmAugmentation::new(
                &costs[c].cost,
                &anchors[c],
                &policy[c].linearisation,
                &cond.duals,
                settings.max_entropy_weight,
            )?;
            let model = &models[c];
            let (x0, s0) = (&model.initial_mean, &model.initial_covariance);
            let settings = dual_settings(cond);
            dual_gradient_descent(
                &model.dynamics,
                x0,
                s0,
                &augmentation,
                &anchors[c],
                &settings,
                cond.condition,
            )
        })
        .collect();
    let mut updates = Vec::with_capacity(results.len());
    for ((cond, anchor), result) in conditions.iter_mut().zip(anchors).zip(results) {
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
