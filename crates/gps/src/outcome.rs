//! What one outer iteration reports besides the new training state: for logs and reports.

use lfd_core::lqg::DualResult;
use lfd_core::{LfdError, Sample};
use serde::{Deserialize, Serialize};

/// Why a controller update was rejected, so that its condition kept the controller it
/// sampled with (the anchor of the trust region, which lies within it at any budget).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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

/// Whether an η search's result may replace the controller: its KL to the anchor is at most
/// 10% over the budget ε, the search's own tolerance. When no η up to the bracket's 1e16
/// meets that, the anchor itself is kept: it is the η → ∞ limit and the one controller
/// certain to lie within the trust region (the reference keeps the result and logs a
/// warning). This happens in the bottle, whose fitted closed-loop dynamics can grow by a
/// factor of about 1.8 per step over 45 of its 60 steps: the cost's curvature, carried back
/// through them, outweighs η = 1e16 at the early steps, and so does the rounding of the
/// backward pass.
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

/// Wall-clock time of the parts of an iteration, in seconds: also the `wall_seconds` of the
/// training log's `/metrics` messages, as they are written and read back (the fields in the
/// order of their names, as those messages list their keys).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "json-schema", derive(schemars::JsonSchema))]
pub struct Timings {
    /// The dynamics fit, the correspondence weights and the LfD costs.
    pub dynamics_fit: f64,
    /// The policy's linearisation at every condition (4.6: re-evaluating the policy at the
    /// samples and fitting its GMM prior and conditional), in every inner iteration. Absent
    /// (read as 0) in logs written before 9432ff8, which counted it in no part.
    #[serde(default)]
    pub policy_linearisation: f64,
    pub policy_training: f64,
    pub sampling: f64,
    pub trajectory_optimisation: f64,
}

/// What one condition did in an iteration.
#[derive(Debug, Clone)]
pub struct ConditionOutcome<R> {
    /// The controller's N samples.
    pub samples: Vec<Sample>,
    /// The environment's report of each sample; sample 0's holds a recording.
    pub sample_reports: Vec<R>,
    /// The reports of the noise-free policy rollouts (none in iteration 0 or with
    /// `policy_rollouts` 0); their samples joined the policy's regression data.
    pub policy_reports: Vec<R>,
    /// One noise-free rollout (u = K x + k) of the sampling controller: where it falls short
    /// of the samples, the controller's success comes from its exploration noise, which a
    /// deterministic policy cannot copy.
    pub controller_mean: R,
    /// Normalised correspondence weights [T, D].
    pub correspondence: Vec<f64>,
    /// The mean LfD cost of the samples.
    pub mean_cost: f64,
    /// KL of the last controller update.
    pub update_kl: f64,
    /// Its budget ε = base_kl_step · step multiplier · T.
    pub kl_budget: f64,
    /// η after the update.
    pub kl_multiplier: f64,
    /// Why the condition kept its controller this iteration, if it did.
    pub rejection: Option<UpdateRejection>,
    /// The mean policy-controller KL per step after the update.
    pub policy_kl: f64,
}

/// What one outer iteration produced.
#[derive(Debug, Clone)]
pub struct IterationOutcome<R> {
    pub conditions: Vec<ConditionOutcome<R>>,
    /// The last policy update's loss; None when the iteration did not update the policy
    /// (BADMM's first iteration with one inner iteration: the policy is not trained before
    /// the first trajectory update).
    pub policy_loss: Option<f64>,
    pub seconds: Timings,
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
