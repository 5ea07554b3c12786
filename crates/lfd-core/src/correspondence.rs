//! Per-time-step correspondence weights between C controllers and D demonstrations
//! (docs/design.md 4.1): the Hershey-Olsen variational upper bound on the KL divergence between
//! the controller mixture p = Σ_j w_j p_j and the demonstration mixture d = Σ_i v_i d_i,
//!
//! ```text
//! KL(p ‖ d) <= B(a, b) = Σ_ij a_ij KL(p_j ‖ d_i) + Σ_ij a_ij ln(a_ij / b_ij),
//! Σ_i a_ij = w_j,  Σ_j b_ij = v_i,
//! ```
//!
//! minimised by alternating the closed forms
//!
//! ```text
//! b_ij = v_i a_ij / Σ_j' a_ij'
//! a_ij = w_j b_ij exp(-KL_ij) / Σ_i' b_i'j exp(-KL_i'j)
//! ```
//!
//! independently at every step t, with p_j the object-centric marginal of controller j at t
//! and d_i = N(μ_it, Σ_i). Every update is done on ln a and ln b with log-sum-exp, so KLs in
//! the thousands neither underflow nor give NaN. Each update minimises B exactly over one
//! block, so B never increases from sweep to sweep.

use crate::demo_targets::DemoTargets;
use crate::error::{check_finite_len, LfdError, Result};
use crate::gaussian::{kl_factored, Gaussian};
use crate::layout::StateLayout;

/// How the controller-demonstration weights a_ij are chosen.
#[derive(Debug, Clone, PartialEq)]
pub enum CorrespondenceMode {
    /// Minimise the variational bound by alternating the a and b updates.
    Variational,
    /// A fixed assignment: controller j follows demonstration `demo_of_controller[j]` alone
    /// (a_ij = w_j for that i, 0 otherwise).
    Oracle { demo_of_controller: Vec<usize> },
}

/// Options of [`correspondence_weights`].
#[derive(Debug, Clone, PartialEq)]
pub struct CorrespondenceOptions {
    /// w_j, positive; normalised to sum to 1. None: uniform.
    pub controller_weights: Option<Vec<f64>>,
    /// v_i, positive; normalised to sum to 1. None: uniform.
    pub demo_weights: Option<Vec<f64>>,
    /// Stop when the bound changes by less than `tolerance * max(1, |bound|)` in a sweep.
    pub tolerance: f64,
    /// The most a/b sweeps per time step.
    pub max_sweeps: usize,
    pub mode: CorrespondenceMode,
}

impl Default for CorrespondenceOptions {
    fn default() -> Self {
        CorrespondenceOptions {
            controller_weights: None,
            demo_weights: None,
            tolerance: 1e-10,
            max_sweeps: 1000,
            mode: CorrespondenceMode::Variational,
        }
    }
}

/// The correspondence at every step: arrays are [T, C, D] flat (`a[(t*C + j)*D + i]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Correspondence {
    pub horizon: usize,
    pub controllers: usize,
    pub demos: usize,
    /// KL(p_jt ‖ d_it).
    pub kl: Vec<f64>,
    /// ln a_ijt (−∞ where a is exactly zero, as in oracle mode).
    pub log_weights: Vec<f64>,
    /// a_ijt.
    pub weights: Vec<f64>,
    /// ω_ijt = a_ijt / Σ_i' a_i'jt: controller j's weights, summing to 1 over i.
    pub normalised: Vec<f64>,
    /// The bound B at step t before the first sweep and after each sweep (one value, the
    /// bound at the fixed a, in oracle mode).
    pub bound_per_sweep: Vec<Vec<f64>>,
    /// Sweeps done at step t (0 in oracle mode).
    pub sweeps: Vec<usize>,
}

impl Correspondence {
    /// ω_ijt for controller j at step t, one value per demonstration.
    pub fn normalised_at(&self, t: usize, j: usize) -> &[f64] {
        let start = (t * self.controllers + j) * self.demos;
        &self.normalised[start..start + self.demos]
    }
}

/// Object-centric marginals of one controller from its state-action marginals (the forward
/// pass): mean [T, dX+dU] and covariance [T, dX+dU, dX+dU] give x̄ means [T, k] and
/// covariances [T, k, k], the x̄ block (`layout.object_range()`) of each.
pub fn object_marginals(
    layout: &StateLayout,
    horizon: usize,
    state_action_mean: &[f64],
    state_action_covariance: &[f64],
) -> Result<(Vec<f64>, Vec<f64>)> {
    let d = layout.state_dim() + layout.action_dim();
    check_finite_len(
        "state-action marginal means",
        state_action_mean,
        horizon * d,
    )?;
    check_finite_len(
        "state-action marginal covariances",
        state_action_covariance,
        horizon * d * d,
    )?;
    let r = layout.object_range();
    let k = r.len();
    let mut means = Vec::with_capacity(horizon * k);
    let mut covs = Vec::with_capacity(horizon * k * k);
    for t in 0..horizon {
        means.extend_from_slice(&state_action_mean[t * d + r.start..t * d + r.end]);
        for i in r.clone() {
            let row = (t * d + i) * d;
            covs.extend_from_slice(&state_action_covariance[row + r.start..row + r.end]);
        }
    }
    Ok((means, covs))
}

/// The correspondence weights of the module doc for C controllers whose object-centric
/// marginals are `controller_means` [T, C, k] and `controller_covariances` [T, C, k, k],
/// against `targets`.
///
/// The stages: check the inputs, the pairwise KL_ijt (`pairwise_kl`), the bound minimised
/// independently at each step (`StepMinimiser`), then a and ω from ln a
/// (`weights_from_log`).
pub fn correspondence_weights(
    controller_means: &[f64],
    controller_covariances: &[f64],
    controllers: usize,
    targets: &DemoTargets,
    options: &CorrespondenceOptions,
) -> Result<Correspondence> {
    let (t_len, d_len, k) = (targets.horizon(), targets.count(), targets.object_dim());
    let c_len = controllers;
    check_marginal_shapes(controller_means, controller_covariances, c_len, t_len, k)?;
    let log_w = log_normalised_weights("controller_weights", &options.controller_weights, c_len)?;
    let log_v = log_normalised_weights("demo_weights", &options.demo_weights, d_len)?;
    check_options(options, c_len, d_len)?;

    let kl = pairwise_kl(controller_means, controller_covariances, c_len, targets)?;

    let cd = c_len * d_len;
    let mut log_a = vec![0.0; t_len * cd];
    let mut bound_per_sweep = Vec::with_capacity(t_len);
    let mut sweeps = vec![0; t_len];
    let mut step = StepMinimiser::new(&log_w, &log_v);
    for t in 0..t_len {
        let kl_t = &kl[t * cd..(t + 1) * cd];
        let la = &mut log_a[t * cd..(t + 1) * cd];
        let trace = match &options.mode {
            CorrespondenceMode::Oracle { demo_of_controller } => {
                step.oracle(demo_of_controller, kl_t, la)
            }
            CorrespondenceMode::Variational => step.variational(kl_t, options, la, &mut sweeps[t]),
        };
        bound_per_sweep.push(trace);
    }

    let (weights, normalised) = weights_from_log(&log_a, d_len);
    Ok(Correspondence {
        horizon: t_len,
        controllers: c_len,
        demos: d_len,
        kl,
        log_weights: log_a,
        weights,
        normalised,
        bound_per_sweep,
        sweeps,
    })
}

/// At least one controller, and finite marginals of [T, C, k] means and [T, C, k, k]
/// covariances.
fn check_marginal_shapes(
    controller_means: &[f64],
    controller_covariances: &[f64],
    c_len: usize,
    t_len: usize,
    k: usize,
) -> Result<()> {
    if c_len == 0 {
        return Err(LfdError::shape("controllers", "at least one", 0));
    }
    check_finite_len(
        "controller marginal means",
        controller_means,
        t_len * c_len * k,
    )?;
    check_finite_len(
        "controller marginal covariances",
        controller_covariances,
        t_len * c_len * k * k,
    )
}

/// A finite non-negative tolerance, and in oracle mode one existing demonstration per
/// controller.
fn check_options(options: &CorrespondenceOptions, c_len: usize, d_len: usize) -> Result<()> {
    if !(options.tolerance.is_finite() && options.tolerance >= 0.0) {
        return Err(LfdError::InvalidParameter {
            what: "tolerance".into(),
            reason: format!("must be finite and non-negative, got {}", options.tolerance),
        });
    }
    if let CorrespondenceMode::Oracle { demo_of_controller } = &options.mode {
        if demo_of_controller.len() != c_len {
            return Err(LfdError::shape(
                "oracle demo_of_controller",
                c_len,
                demo_of_controller.len(),
            ));
        }
        if let Some(j) = demo_of_controller.iter().position(|&i| i >= d_len) {
            return Err(LfdError::InvalidParameter {
                what: "oracle demo_of_controller".into(),
                reason: format!(
                    "controller {j} is assigned demonstration {}, but there are {d_len}",
                    demo_of_controller[j]
                ),
            });
        }
    }
    Ok(())
}

/// KL_ijt = KL(p_jt ‖ d_it) for every step, controller and demonstration, [T, C, D] flat:
/// the cost term of the bound, fixed while a and b alternate.
fn pairwise_kl(
    controller_means: &[f64],
    controller_covariances: &[f64],
    c_len: usize,
    targets: &DemoTargets,
) -> Result<Vec<f64>> {
    let (t_len, d_len, k) = (targets.horizon(), targets.count(), targets.object_dim());
    let mut kl = vec![0.0; t_len * c_len * d_len];
    let mut work = vec![0.0; k];
    for t in 0..t_len {
        let demos: Vec<Gaussian> = (0..d_len)
            .map(|i| targets.gaussian(t, i))
            .collect::<Result<_>>()?;
        for j in 0..c_len {
            let start = t * c_len + j;
            let p = Gaussian::new(
                &format!("marginal of controller {j} at step {t}"),
                controller_means[start * k..(start + 1) * k].to_vec(),
                controller_covariances[start * k * k..(start + 1) * k * k].to_vec(),
            )?;
            for (i, q) in demos.iter().enumerate() {
                kl[start * d_len + i] = kl_factored(&p, q, &mut work);
            }
        }
    }
    Ok(kl)
}

/// The bound minimised at one step t, over the [C, D] block of ln a; holds ln w, ln v and
/// the ln b and scratch buffers reused from step to step.
struct StepMinimiser<'w> {
    log_w: &'w [f64],
    log_v: &'w [f64],
    log_b: Vec<f64>,
    scratch: Vec<f64>,
}

impl<'w> StepMinimiser<'w> {
    fn new(log_w: &'w [f64], log_v: &'w [f64]) -> Self {
        let (c_len, d_len) = (log_w.len(), log_v.len());
        StepMinimiser {
            log_w,
            log_v,
            log_b: vec![0.0; c_len * d_len],
            scratch: vec![0.0; c_len.max(d_len)],
        }
    }

    /// Oracle mode: a_ij = w_j for the assigned i and 0 elsewhere, b its closed form; the
    /// trace is the one bound at that fixed a.
    fn oracle(&mut self, demo_of_controller: &[usize], kl_t: &[f64], la: &mut [f64]) -> Vec<f64> {
        let (c_len, d_len) = (self.log_w.len(), self.log_v.len());
        for j in 0..c_len {
            for i in 0..d_len {
                la[j * d_len + i] = if demo_of_controller[j] == i {
                    self.log_w[j]
                } else {
                    f64::NEG_INFINITY
                };
            }
        }
        update_log_b(
            la,
            self.log_v,
            c_len,
            d_len,
            &mut self.log_b,
            &mut self.scratch,
        );
        vec![bound(la, &self.log_b, kl_t)]
    }

    /// Variational mode: start from a_ij = b_ij = w_j v_i, then alternate the b and a
    /// updates until the bound changes by at most `tolerance * max(1, |B|)` or
    /// `max_sweeps` sweeps are done (counted in `sweeps`). Returns the bound before the
    /// first sweep and after each.
    fn variational(
        &mut self,
        kl_t: &[f64],
        options: &CorrespondenceOptions,
        la: &mut [f64],
        sweeps: &mut usize,
    ) -> Vec<f64> {
        let (c_len, d_len) = (self.log_w.len(), self.log_v.len());
        for j in 0..c_len {
            for i in 0..d_len {
                la[j * d_len + i] = self.log_w[j] + self.log_v[i];
            }
        }
        self.log_b.copy_from_slice(la);
        let mut trace = vec![bound(la, &self.log_b, kl_t)];
        while *sweeps < options.max_sweeps {
            update_log_b(
                la,
                self.log_v,
                c_len,
                d_len,
                &mut self.log_b,
                &mut self.scratch,
            );
            update_log_a(
                &self.log_b,
                kl_t,
                self.log_w,
                c_len,
                d_len,
                la,
                &mut self.scratch,
            );
            *sweeps += 1;
            let value = bound(la, &self.log_b, kl_t);
            let previous = *trace.last().unwrap_or(&value);
            trace.push(value);
            if (previous - value).abs() <= options.tolerance * value.abs().max(1.0) {
                break;
            }
        }
        trace
    }
}

/// a = exp(ln a), and ω_ij = exp(ln a_ij − ln Σ_i' a_i'j): each controller's weights
/// normalised over the D demonstrations of its row.
fn weights_from_log(log_a: &[f64], d_len: usize) -> (Vec<f64>, Vec<f64>) {
    let weights: Vec<f64> = log_a.iter().map(|l| l.exp()).collect();
    let mut normalised = vec![0.0; log_a.len()];
    for (row, out) in log_a
        .chunks_exact(d_len)
        .zip(normalised.chunks_exact_mut(d_len))
    {
        let total = log_sum_exp(row);
        for i in 0..d_len {
            out[i] = (row[i] - total).exp();
        }
    }
    (weights, normalised)
}

/// ln of the weights normalised to sum to 1 (uniform when None).
fn log_normalised_weights(what: &str, weights: &Option<Vec<f64>>, n: usize) -> Result<Vec<f64>> {
    match weights {
        None => Ok(vec![-(n as f64).ln(); n]),
        Some(w) => {
            check_finite_len(what, w, n)?;
            if let Some(i) = w.iter().position(|&x| x.is_nan() || x <= 0.0) {
                return Err(LfdError::InvalidParameter {
                    what: what.to_string(),
                    reason: format!("weight {i} is {}, expected positive", w[i]),
                });
            }
            let total: f64 = w.iter().sum();
            Ok(w.iter().map(|x| (x / total).ln()).collect())
        }
    }
}

/// ln Σ exp(values), −∞ for an empty or all −∞ input.
fn log_sum_exp(values: &[f64]) -> f64 {
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return f64::NEG_INFINITY;
    }
    max + values.iter().map(|v| (v - max).exp()).sum::<f64>().ln()
}

/// ln b_ij = ln v_i + ln a_ij − ln Σ_j' a_ij' (b = 0 where a demonstration has no weight).
fn update_log_b(
    log_a: &[f64],
    log_v: &[f64],
    c_len: usize,
    d_len: usize,
    log_b: &mut [f64],
    scratch: &mut [f64],
) {
    for i in 0..d_len {
        for j in 0..c_len {
            scratch[j] = log_a[j * d_len + i];
        }
        let total = log_sum_exp(&scratch[..c_len]);
        for j in 0..c_len {
            log_b[j * d_len + i] = if total == f64::NEG_INFINITY {
                f64::NEG_INFINITY
            } else {
                log_v[i] + log_a[j * d_len + i] - total
            };
        }
    }
}

/// ln a_ij = ln w_j + ln b_ij − KL_ij − ln Σ_i' exp(ln b_i'j − KL_i'j).
fn update_log_a(
    log_b: &[f64],
    kl: &[f64],
    log_w: &[f64],
    c_len: usize,
    d_len: usize,
    log_a: &mut [f64],
    scratch: &mut [f64],
) {
    for j in 0..c_len {
        for i in 0..d_len {
            scratch[i] = log_b[j * d_len + i] - kl[j * d_len + i];
        }
        let total = log_sum_exp(&scratch[..d_len]);
        for i in 0..d_len {
            log_a[j * d_len + i] = log_w[j] + scratch[i] - total;
        }
    }
}

/// B(a, b) = Σ_ij a_ij (KL_ij + ln a_ij − ln b_ij), with 0 ln 0 = 0.
fn bound(log_a: &[f64], log_b: &[f64], kl: &[f64]) -> f64 {
    log_a
        .iter()
        .zip(log_b)
        .zip(kl)
        .filter(|((la, _), _)| **la > f64::NEG_INFINITY)
        .map(|((la, lb), k)| la.exp() * (k + la - lb))
        .sum()
}
