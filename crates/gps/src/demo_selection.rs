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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::*;
    use lfd_core::{BlockKind, StateBlock};

    /// x = (pressure, marker position (3), marker velocity (3)), one action: x̄ = x[1..7].
    fn layout() -> StateLayout {
        let block = |kind, size| StateBlock { kind, size };
        StateLayout::new(
            vec![
                block(BlockKind::Pressures, 1),
                block(BlockKind::MarkerPositions, 3),
                block(BlockKind::MarkerVelocities, 3),
            ],
            vec!["m".into()],
            1,
        )
        .unwrap()
    }

    /// Demonstrations over T steps whose marker sits at `x[d][t]` on the first axis, at rest,
    /// with the diagonal tracking covariance (`position_var` × 3, `velocity_var` × 3).
    fn targets(x: &[Vec<f64>], position_var: f64, velocity_var: f64) -> DemoTargets {
        let (count, horizon) = (x.len(), x[0].len());
        let mut means = Vec::new();
        for t in 0..horizon {
            for demo in x {
                means.extend([demo[t], 0.0, 0.0, 0.0, 0.0, 0.0]);
            }
        }
        let mut cov = vec![0.0; count * 36];
        for d in 0..count {
            for i in 0..6 {
                cov[d * 36 + i * 6 + i] = if i < 3 { position_var } else { velocity_var };
            }
        }
        DemoTargets::new(horizon, count, 6, means, cov).unwrap()
    }

    /// A sample whose state at t is (pressure p[t], marker (x[t], 0, 0), velocity (v[t], 0, 0))
    /// with action u[t].
    fn hand_sample(p: &[f64], x: &[f64], v: &[f64], u: &[f64]) -> Sample {
        let states = (0..x.len())
            .flat_map(|t| [p[t], x[t], 0.0, 0.0, v[t], 0.0, 0.0])
            .collect();
        sample(0, 7, 1, states, u.to_vec())
    }

    fn terms(action_penalty: f64, pressure_penalty: f64) -> crate::TrajectorySettings {
        crate::TrajectorySettings {
            action_penalty,
            pressure_penalty,
            ..trajectory_settings(1.0)
        }
    }

    fn costs(
        targets: &DemoTargets,
        selection: &DemoSelection,
        terms: &crate::TrajectorySettings,
        samples: &[Vec<Sample>],
    ) -> Vec<ConditionCost> {
        let slices: Vec<&[Sample]> = samples.iter().map(Vec::as_slice).collect();
        let names: Vec<String> = (0..samples.len()).map(|c| format!("c{c}")).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        condition_costs::<NoError, NoError>(&layout(), targets, selection, terms, &slices, &names)
            .unwrap()
    }

    /// With one controller the variational bound has a closed form: b_i = v_i and
    /// a_i ∝ v_i exp(−KL_i), so the weights are softmax(−KL) over the demonstrations. When
    /// every demonstration has the same Σ, the KLs from the samples' Gaussian N(x̄_t, S_t)
    /// differ only in ½ (x̄_t − μ_i)ᵀ Σ⁻¹ (x̄_t − μ_i): with the samples' marker 0.1 and 0.2
    /// from the two demonstrations (σ² = 0.01), ½ (1 − 4) = −1.5 and ω_0 = 1/(1 + e^−1.5) at
    /// t = 0; at t = 1 the samples have moved to 0.2 and 0.1 away, and the weights swap: the
    /// correspondence is per time step.
    #[test]
    fn one_controllers_weights_are_the_softmax_of_minus_the_kl_at_each_step() {
        let targets = targets(&[vec![0.0, 0.0], vec![0.3, 0.3]], 0.01, 0.01);
        // Marker means 0.1 at t = 0 and 0.2 at t = 1, with a spread (the same for both KLs).
        let samples = vec![vec![
            hand_sample(&[0.0; 2], &[0.05, 0.15], &[0.0; 2], &[0.0; 2]),
            hand_sample(&[0.0; 2], &[0.15, 0.25], &[0.0; 2], &[0.0; 2]),
        ]];
        let out = costs(
            &targets,
            &DemoSelection::MixtureKl,
            &terms(0.0, 0.0),
            &samples,
        );
        let w0 = 1.0 / (1.0 + (-1.5f64).exp());
        let expected = [w0, 1.0 - w0, 1.0 - w0, w0];
        for (got, want) in out[0].weights.iter().zip(expected) {
            assert_close(*got, want, 1e-9, "ω");
        }
    }

    /// With two controllers whose samples sit on different demonstrations (0.5 m apart,
    /// σ = 1 cm), the mixture bound gives each controller its own demonstration.
    #[test]
    fn each_controller_selects_the_demonstration_its_samples_follow() {
        let targets = targets(&[vec![0.0; 3], vec![0.5; 3]], 1e-4, 1e-2);
        let at = |x: f64| vec![hand_sample(&[0.0; 3], &[x; 3], &[0.0; 3], &[0.0; 3]); 2];
        let out = costs(
            &targets,
            &DemoSelection::MixtureKl,
            &terms(0.0, 0.0),
            &[at(0.5), at(0.0)],
        );
        for t in 0..3 {
            assert!(out[0].weights[t * 2 + 1] > 0.999, "{:?}", out[0].weights);
            assert!(out[1].weights[t * 2] > 0.999, "{:?}", out[1].weights);
        }
    }

    /// An oracle assignment (here crossed: controller 0 follows demonstration 1) gives one-hot
    /// weights, and the LfD cost (design 4.2) of a one-hot weight is that demonstration's
    /// tracking cost: ℓ_t = ½ (x̄_t − μ_dt)ᵀ Σ_d⁻¹ (x̄_t − μ_dt) + ½ r u_t² + ½ w p_t², the last
    /// on the chamber pressure. The condition's mean cost is the mean over its samples of
    /// Σ_t ℓ_t, computed here term by term.
    #[test]
    fn an_oracle_assignment_costs_the_tracking_error_to_its_demonstration() {
        let demos = [vec![0.0, 0.1], vec![0.3, 0.2]];
        let (pos_var, vel_var) = (0.01, 0.04);
        let targets = targets(&demos, pos_var, vel_var);
        let (r, w) = (0.1, 2.0);
        let samples = vec![
            vec![
                hand_sample(&[0.5, 1.0], &[0.25, 0.3], &[0.1, -0.2], &[1.0, -2.0]),
                hand_sample(&[0.0, 0.2], &[0.35, 0.1], &[0.0, 0.3], &[0.5, 0.0]),
            ],
            vec![hand_sample(
                &[0.1, 0.0],
                &[0.05, 0.05],
                &[0.2, 0.0],
                &[0.0, 1.0],
            )],
        ];
        let assignment = [1, 0];
        let selection = DemoSelection::Oracle {
            demo_of_controller: assignment.to_vec(),
        };
        let out = costs(&targets, &selection, &terms(r, w), &samples);
        for (c, cost) in out.iter().enumerate() {
            let d = assignment[c];
            let one_hot: Vec<f64> = (0..2)
                .flat_map(|_| (0..2).map(move |i| if i == d { 1.0 } else { 0.0 }))
                .collect();
            assert_eq!(cost.weights, one_hot);
            let total: f64 = samples[c]
                .iter()
                .map(|s| {
                    (0..2)
                        .map(|t| {
                            let x = s.state(t);
                            let (p, pos, vel, u) = (x[0], x[1], x[4], s.action(t)[0]);
                            0.5 * (pos - demos[d][t]).powi(2) / pos_var
                                + 0.5 * vel * vel / vel_var
                                + 0.5 * r * u * u
                                + 0.5 * w * p * p
                        })
                        .sum::<f64>()
                })
                .sum();
            let mean = total / samples[c].len() as f64;
            assert_close(cost.mean_cost, mean, 1e-9, "mean cost");
        }
    }

    /// With the single-demonstration selection every controller follows the one
    /// demonstration the targets hold (weight 1 at every step).
    #[test]
    fn a_single_demonstration_is_every_controllers() {
        let targets = targets(&[vec![0.2, 0.2]], 0.01, 0.01);
        let at = |x: f64| vec![hand_sample(&[0.0; 2], &[x; 2], &[0.0; 2], &[0.0; 2]); 2];
        let out = costs(
            &targets,
            &DemoSelection::Single,
            &terms(0.0, 0.0),
            &[at(0.0), at(5.0)],
        );
        for cost in &out {
            assert_eq!(cost.weights, [1.0, 1.0]);
        }
    }
}
