//! BADMM dual variables of one condition: the Lagrange multipliers λ_K [T, dU, dX],
//! λ_k [T, dU] and the policy weights ν_t [T], with the dual step and the ν update
//! (`AlgorithmBADMM._policy_dual_step` of cbfinn/gps).
//!
//! Dual step, with the controller (K_t, k_t, precision P_t), the policy's means π_i,t at
//! the N sample states x_i,t and the policy linearisation gains K^π_t:
//!
//! ```text
//! λ_k,t ← λ_k,t - α ν_t P_t · mean_i(K_t x_i,t + k_t - π_i,t)
//! λ_K,t ← λ_K,t - α_K ν_t P_t (K_t - K^π_t)
//! ```
//!
//! (α = `policy_dual_rate`, 0.1 by default; α_K = `policy_dual_rate_covar`, 0 by default.)

use crate::controller::LinearGaussianController;
use crate::error::{check_finite, check_finite_len, LfdError, Result};

/// λ_K, λ_k and ν_t of one condition.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BadmmDuals {
    pub horizon: usize,
    pub state_dim: usize,
    pub action_dim: usize,
    /// λ_K [T, dU, dX] flat.
    pub lambda_gain: Vec<f64>,
    /// λ_k [T, dU] flat.
    pub lambda_bias: Vec<f64>,
    /// ν_t [T], the weight of the KL to the policy.
    pub policy_weight: Vec<f64>,
}

/// Rates of the dual step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DualRates {
    /// α for λ_k (`policy_dual_rate`).
    pub mean_rate: f64,
    /// α_K for λ_K (`policy_dual_rate_covar`).
    pub gain_rate: f64,
}

impl Default for DualRates {
    fn default() -> Self {
        DualRates {
            mean_rate: 0.1,
            gain_rate: 0.0,
        }
    }
}

/// How ν_t changes after the last inner iteration, given the sample estimate of the
/// policy-controller KL per step kl_t (`fixed_lg_step` of the reference).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PolicyWeightRule {
    /// `fixed_lg_step = 0` (default): a dual gradient step ν_t ← max(ν_t + s·kl_t, 0).
    DualGradient { step: f64 },
    /// `fixed_lg_step = 1`: ν_t ← max(ν_t + s, 0).
    Fixed { step: f64 },
    /// `fixed_lg_step = 2`: with r_t = kl_t / kl_t(previous step), ν_t ← ν_t/2 if r_t < 0.8,
    /// ν_t ← 2ν_t if r_t >= 0.95 (only when a previous KL exists).
    RelativeChange,
    /// `fixed_lg_step = 3`: with m, s the mean and standard deviation of kl over t,
    /// ν_t ← ν_t·decrease if kl_t < m - lower·s, ν_t ← ν_t·increase if kl_t >= m + upper·s
    /// (only when a previous KL exists).
    Spread {
        lower: f64,
        upper: f64,
        decrease: f64,
        increase: f64,
    },
}

impl BadmmDuals {
    /// λ = 0 and ν_t = `initial_weight` (`init_pol_wt`, 0.01 by default).
    pub fn new(
        horizon: usize,
        state_dim: usize,
        action_dim: usize,
        initial_weight: f64,
    ) -> Result<Self> {
        if horizon == 0 || state_dim == 0 || action_dim == 0 {
            return Err(LfdError::shape(
                "BADMM dual dimensions",
                "positive T, dX, dU",
                format!("T={horizon}, dX={state_dim}, dU={action_dim}"),
            ));
        }
        if !(initial_weight.is_finite() && initial_weight >= 0.0) {
            return Err(LfdError::InvalidParameter {
                what: "init_pol_wt".into(),
                reason: format!("must be finite and >= 0, got {initial_weight}"),
            });
        }
        Ok(BadmmDuals {
            horizon,
            state_dim,
            action_dim,
            lambda_gain: vec![0.0; horizon * action_dim * state_dim],
            lambda_bias: vec![0.0; horizon * action_dim],
            policy_weight: vec![initial_weight; horizon],
        })
    }

    /// Duals from flat arrays; checks sizes, finiteness and ν_t >= 0.
    pub fn from_parts(
        horizon: usize,
        state_dim: usize,
        action_dim: usize,
        lambda_gain: Vec<f64>,
        lambda_bias: Vec<f64>,
        policy_weight: Vec<f64>,
    ) -> Result<Self> {
        let mut duals = Self::new(horizon, state_dim, action_dim, 0.0)?;
        check_finite_len("lambda_K", &lambda_gain, horizon * action_dim * state_dim)?;
        check_finite_len("lambda_k", &lambda_bias, horizon * action_dim)?;
        check_finite_len("pol_wt", &policy_weight, horizon)?;
        if let Some(t) = policy_weight.iter().position(|w| *w < 0.0) {
            return Err(LfdError::InvalidParameter {
                what: "pol_wt".into(),
                reason: format!("must be >= 0, got {} at step {t}", policy_weight[t]),
            });
        }
        duals.lambda_gain = lambda_gain;
        duals.lambda_bias = lambda_bias;
        duals.policy_weight = policy_weight;
        Ok(duals)
    }

    /// (T, dX, dU).
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.horizon, self.state_dim, self.action_dim)
    }
    /// λ_K,t, dU x dX.
    pub fn lambda_gain_at(&self, t: usize) -> &[f64] {
        let n = self.action_dim * self.state_dim;
        &self.lambda_gain[t * n..(t + 1) * n]
    }
    /// λ_k,t.
    pub fn lambda_bias_at(&self, t: usize) -> &[f64] {
        &self.lambda_bias[t * self.action_dim..(t + 1) * self.action_dim]
    }

    fn check_controller(&self, what: &str, c: &LinearGaussianController) -> Result<()> {
        let b = (c.horizon(), c.state_dim(), c.action_dim());
        if self.dims() != b {
            return Err(LfdError::shape(
                what,
                format!("{:?} (the duals' T, dX, dU)", self.dims()),
                format!("{b:?}"),
            ));
        }
        Ok(())
    }

    /// The dual step of the module doc. `states` [N, T, dX] are the sample states,
    /// `policy_means` [N, T, dU] the policy's mean actions at them, `policy` the policy's
    /// local linearisation (only its gains are read).
    pub fn dual_step(
        &mut self,
        controller: &LinearGaussianController,
        policy: &LinearGaussianController,
        n_samples: usize,
        states: &[f64],
        policy_means: &[f64],
        rates: DualRates,
    ) -> Result<()> {
        self.check_controller("controller vs BADMM duals (T, dX, dU)", controller)?;
        self.check_controller("policy linearisation vs BADMM duals (T, dX, dU)", policy)?;
        let (horizon, dx, du) = self.dims();
        if n_samples == 0 {
            return Err(LfdError::shape("dual step samples", "N >= 1", 0));
        }
        check_finite_len("sample states", states, n_samples * horizon * dx)?;
        check_finite_len("policy means", policy_means, n_samples * horizon * du)?;
        check_finite("dual rates", &[rates.mean_rate, rates.gain_rate])?;
        let mut gap = vec![0.0; du];
        for t in 0..horizon {
            let (gain, bias, prec) = (
                controller.gain(t),
                controller.bias(t),
                controller.precision(t),
            );
            gap.fill(0.0);
            for i in 0..n_samples {
                let x = &states[(i * horizon + t) * dx..(i * horizon + t + 1) * dx];
                let pi = &policy_means[(i * horizon + t) * du..(i * horizon + t + 1) * du];
                for a in 0..du {
                    let u: f64 = bias[a]
                        + gain[a * dx..(a + 1) * dx]
                            .iter()
                            .zip(x)
                            .map(|(g, xv)| g * xv)
                            .sum::<f64>();
                    gap[a] += (u - pi[a]) / n_samples as f64;
                }
            }
            let wt = self.policy_weight[t];
            let lk = &mut self.lambda_bias[t * du..(t + 1) * du];
            for a in 0..du {
                let pg: f64 = (0..du).map(|b| prec[a * du + b] * gap[b]).sum();
                lk[a] -= rates.mean_rate * wt * pg;
            }
            let pol_gain = policy.gain(t);
            let lkk = &mut self.lambda_gain[t * du * dx..(t + 1) * du * dx];
            for a in 0..du {
                for j in 0..dx {
                    let pd: f64 = (0..du)
                        .map(|b| prec[a * du + b] * (gain[b * dx + j] - pol_gain[b * dx + j]))
                        .sum();
                    lkk[a * dx + j] -= rates.gain_rate * wt * pd;
                }
            }
        }
        Ok(())
    }

    /// The ν update of `rule` from the per-step policy KL `kl` (this inner iteration) and
    /// `previous_kl` (the last update's, if any).
    pub fn update_policy_weights(
        &mut self,
        rule: PolicyWeightRule,
        kl: &[f64],
        previous_kl: Option<&[f64]>,
    ) -> Result<()> {
        let horizon = self.horizon;
        check_finite_len("policy KL per step", kl, horizon)?;
        if let Some(p) = previous_kl {
            check_finite_len("previous policy KL per step", p, horizon)?;
        }
        match rule {
            PolicyWeightRule::DualGradient { step } => {
                for (w, k) in self.policy_weight.iter_mut().zip(kl) {
                    *w = (*w + step * k).max(0.0);
                }
            }
            PolicyWeightRule::Fixed { step } => {
                for w in self.policy_weight.iter_mut() {
                    *w = (*w + step).max(0.0);
                }
            }
            PolicyWeightRule::RelativeChange => {
                if let Some(prev) = previous_kl {
                    for ((w, k), p) in self.policy_weight.iter_mut().zip(kl).zip(prev) {
                        let change = k / p;
                        if change < 0.8 {
                            *w *= 0.5;
                        } else if change >= 0.95 {
                            *w *= 2.0;
                        }
                    }
                }
            }
            PolicyWeightRule::Spread {
                lower,
                upper,
                decrease,
                increase,
            } => {
                if previous_kl.is_some() {
                    let n = horizon as f64;
                    let mean = kl.iter().sum::<f64>() / n;
                    let std = (kl.iter().map(|k| (k - mean).powi(2)).sum::<f64>() / n).sqrt();
                    let (lo, hi) = (mean - lower * std, mean + upper * std);
                    for (w, k) in self.policy_weight.iter_mut().zip(kl) {
                        if *k < lo {
                            *w *= decrease;
                        } else if *k >= hi {
                            *w *= increase;
                        }
                    }
                }
            }
        }
        Ok(())
    }
}
