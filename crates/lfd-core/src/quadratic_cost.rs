//! Time-varying quadratic costs over y = [x; u]: ℓ_t(y) = ½ yᵀ C_t y + c_tᵀ y + cc_t.

use serde::{Deserialize, Serialize};

use crate::error::{check_finite_len, LfdError, Result};

/// A quadratic cost expansion over horizon T and dimension d = dX + dU: Hessians C [T, d, d]
/// (symmetric), gradients c [T, d] and constants cc [T], so that
/// ℓ_t(y) = ½ yᵀ C_t y + c_tᵀ y + cc_t.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuadraticCost {
    pub horizon: usize,
    pub state_dim: usize,
    pub action_dim: usize,
    pub hessian: Vec<f64>,
    pub gradient: Vec<f64>,
    pub constant: Vec<f64>,
}

impl QuadraticCost {
    /// The zero cost.
    pub fn zeros(horizon: usize, state_dim: usize, action_dim: usize) -> Self {
        let d = state_dim + action_dim;
        QuadraticCost {
            horizon,
            state_dim,
            action_dim,
            hessian: vec![0.0; horizon * d * d],
            gradient: vec![0.0; horizon * d],
            constant: vec![0.0; horizon],
        }
    }

    /// A cost from flat arrays; checks sizes and finiteness.
    pub fn new(
        horizon: usize,
        state_dim: usize,
        action_dim: usize,
        hessian: Vec<f64>,
        gradient: Vec<f64>,
        constant: Vec<f64>,
    ) -> Result<Self> {
        let d = state_dim + action_dim;
        if horizon == 0 || state_dim == 0 || action_dim == 0 {
            return Err(LfdError::shape(
                "cost dimensions",
                "positive T, dX, dU",
                format!("T={horizon}, dX={state_dim}, dU={action_dim}"),
            ));
        }
        check_finite_len("cost Hessian C", &hessian, horizon * d * d)?;
        check_finite_len("cost gradient c", &gradient, horizon * d)?;
        check_finite_len("cost constant cc", &constant, horizon)?;
        Ok(QuadraticCost {
            horizon,
            state_dim,
            action_dim,
            hessian,
            gradient,
            constant,
        })
    }

    /// d = dX + dU.
    pub fn dim(&self) -> usize {
        self.state_dim + self.action_dim
    }
    /// C_t, d x d row-major.
    pub fn hessian_at(&self, t: usize) -> &[f64] {
        let n = self.dim() * self.dim();
        &self.hessian[t * n..(t + 1) * n]
    }
    /// c_t.
    pub fn gradient_at(&self, t: usize) -> &[f64] {
        &self.gradient[t * self.dim()..(t + 1) * self.dim()]
    }

    /// Adds ½ w Σ_{j ∈ range} x_j² to every time step's cost (C_t[j, j] += w), a quadratic
    /// penalty on one block of the state, e.g. the chamber pressures: it pulls every entry
    /// of the block towards zero, and so makes a chamber that no other term of the cost sees
    /// (a finger that touches nothing) cost something to inflate. `weight` must be finite and
    /// non-negative; 0 leaves the cost as it is.
    pub fn add_state_penalty(&mut self, range: std::ops::Range<usize>, weight: f64) -> Result<()> {
        if !(weight.is_finite() && weight >= 0.0) {
            return Err(LfdError::InvalidParameter {
                what: "state penalty weight".into(),
                reason: format!("must be finite and non-negative, got {weight}"),
            });
        }
        if range.end > self.state_dim {
            return Err(LfdError::shape(
                "penalised state block",
                format!("a range within the {} state entries", self.state_dim),
                format!("{range:?}"),
            ));
        }
        if weight == 0.0 {
            return Ok(());
        }
        let d = self.dim();
        for t in 0..self.horizon {
            for j in range.clone() {
                self.hessian[t * d * d + j * d + j] += weight;
            }
        }
        Ok(())
    }

    /// ℓ_t(y) for one state-action vector.
    pub fn evaluate(&self, t: usize, y: &[f64]) -> f64 {
        let d = self.dim();
        let h = self.hessian_at(t);
        let g = self.gradient_at(t);
        let mut v = self.constant[t];
        for i in 0..d {
            let mut hy = 0.0;
            for j in 0..d {
                hy += h[i * d + j] * y[j];
            }
            v += 0.5 * y[i] * hy + g[i] * y[i];
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_penalty_adds_its_weight_to_the_block_diagonal_only() {
        let mut cost = QuadraticCost::zeros(2, 3, 1);
        cost.add_state_penalty(1..3, 0.5).unwrap();
        let y = [1.0, 2.0, -4.0, 7.0];
        // ½ 0.5 (2² + 4²) at every step; x_0 and u are untouched.
        assert_eq!(cost.evaluate(0, &y), 5.0);
        assert_eq!(cost.evaluate(1, &y), 5.0);
        assert_eq!(cost.hessian_at(0)[0], 0.0);
        let before = cost.clone();
        cost.add_state_penalty(0..3, 0.0).unwrap();
        assert_eq!(cost, before, "weight 0 changes nothing");
        assert!(cost.add_state_penalty(0..1, -1.0).is_err());
        assert!(cost.add_state_penalty(0..1, f64::NAN).is_err());
        assert!(
            cost.add_state_penalty(2..4, 1.0).is_err(),
            "the action is not state"
        );
    }
}
