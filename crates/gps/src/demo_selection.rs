//! Algorithm 1, step 3 (after the dynamics fit, [`crate::iteration`]): which demonstration
//! each controller follows, and its cost.
//!
//! The correspondence weights a_dct (docs/design.md 4.1) come from the KL divergence between
//! each condition's object-centric sample Gaussian N(x̄_ct, S_ct) and each demonstration's
//! N(μ_dt, Σ_d); the LfD cost of a controller (4.2) is the weighted sum over demonstrations
//! of the Mahalanobis distance of its object state to theirs, plus the action penalty.

use lfd_core::correspondence::{correspondence_weights, CorrespondenceMode, CorrespondenceOptions};
use lfd_core::demo_targets::DemoTargets;
use lfd_core::lfd_cost::{lfd_cost, sample_cost};
use lfd_core::{LfdError, QuadraticCost, Sample, StateLayout};

use crate::error::{numerics, GpsError};
use crate::settings::DemoSelection;

/// Regulariser added to the diagonal of the samples' object-centric covariance (m², (m/s)²)
/// before the KL to the demonstrations: the covariance of 5 samples in 12 dimensions is
/// singular.
const OBJECT_COVARIANCE_FLOOR: f64 = 1e-6;

/// One condition's LfD cost and the weights it was built from.
pub struct ConditionCost {
    /// Normalised correspondence weights [T, D].
    pub weights: Vec<f64>,
    pub cost: QuadraticCost,
    /// The mean cost of the condition's samples.
    pub mean_cost: f64,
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

/// The correspondence mode of a selection over `conditions` controllers.
fn correspondence_mode(selection: &DemoSelection, conditions: usize) -> CorrespondenceMode {
    match selection {
        DemoSelection::MixtureKl => CorrespondenceMode::Variational,
        DemoSelection::Oracle { demo_of_controller } => CorrespondenceMode::Oracle {
            demo_of_controller: demo_of_controller.clone(),
        },
        // The single demonstration is the only one in the targets.
        DemoSelection::Single => CorrespondenceMode::Oracle {
            demo_of_controller: vec![0; conditions],
        },
    }
}

/// The correspondence weights of every condition's samples `samples[c]` (condition names
/// `names[c]`, for errors), and each condition's LfD cost with R = `action_penalty` · I of
/// `terms`, plus ½ `pressure_penalty` Σ_c p_c² on the chamber pressures (0 in the paper's
/// cost; see [`crate::TrajectorySettings::pressure_penalty`]).
pub fn condition_costs<E, L>(
    layout: &StateLayout,
    targets: &DemoTargets,
    selection: &DemoSelection,
    terms: &crate::TrajectorySettings,
    samples: &[&[Sample]],
    names: &[&str],
) -> Result<Vec<ConditionCost>, GpsError<E, L>>
where
    E: std::error::Error + 'static,
    L: std::error::Error + 'static,
{
    let conditions = samples.len();
    let horizon = samples[0][0].horizon();
    let k = layout.object_dim();
    let mut means = vec![0.0; horizon * conditions * k];
    let mut covs = vec![0.0; horizon * conditions * k * k];
    for (c, cond_samples) in samples.iter().enumerate() {
        let (m, s) = object_gaussians(layout, cond_samples);
        for t in 0..horizon {
            let dst = (t * conditions + c) * k;
            means[dst..dst + k].copy_from_slice(&m[t * k..(t + 1) * k]);
            let dst = (t * conditions + c) * k * k;
            covs[dst..dst + k * k].copy_from_slice(&s[t * k * k..(t + 1) * k * k]);
        }
    }
    let options = CorrespondenceOptions {
        mode: correspondence_mode(selection, conditions),
        ..Default::default()
    };
    let correspondence = correspondence_weights(&means, &covs, conditions, targets, &options)
        .map_err(numerics("correspondence weights"))?;
    (0..conditions)
        .map(|c| {
            let weights: Vec<f64> = (0..horizon)
                .flat_map(|t| correspondence.normalised_at(t, c).to_vec())
                .collect();
            let context = || format!("LfD cost of condition {}", names[c]);
            let mut cost = lfd_cost(layout, targets, &weights, terms.action_penalty)
                .map_err(numerics(context()))?;
            let pressures = layout.block(lfd_core::BlockKind::Pressures).unwrap_or(0..0);
            cost.add_state_penalty(pressures, terms.pressure_penalty)
                .map_err(numerics(context()))?;
            let total: f64 = samples[c]
                .iter()
                .map(|s| sample_cost(&cost, s))
                .collect::<Result<Vec<_>, LfdError>>()
                .map_err(numerics("sample cost"))?
                .iter()
                .sum();
            let mean_cost = total / samples[c].len() as f64;
            Ok(ConditionCost {
                weights,
                cost,
                mean_cost,
            })
        })
        .collect()
}
