//! Time-varying linear-Gaussian dynamics: x_{t+1} = F_t [x_t; u_t] + f_t + w, w ~ N(0, Σ_t).

use serde::{Deserialize, Serialize};

use crate::error::{check_finite_len, LfdError, Result};

/// Fitted dynamics over horizon T: F [T, dX, dX+dU], f [T, dX], noise covariance
/// [T, dX, dX]. The last step is not used by the forward pass.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinearDynamics {
    pub horizon: usize,
    pub state_dim: usize,
    pub action_dim: usize,
    pub matrix: Vec<f64>,
    pub offset: Vec<f64>,
    pub covariance: Vec<f64>,
}

impl LinearDynamics {
    /// Dynamics from flat arrays; checks sizes and finiteness.
    pub fn new(
        horizon: usize,
        state_dim: usize,
        action_dim: usize,
        matrix: Vec<f64>,
        offset: Vec<f64>,
        covariance: Vec<f64>,
    ) -> Result<Self> {
        let (t, dx, du) = (horizon, state_dim, action_dim);
        if t == 0 || dx == 0 || du == 0 {
            return Err(LfdError::shape(
                "dynamics dimensions",
                "positive T, dX, dU",
                format!("T={t}, dX={dx}, dU={du}"),
            ));
        }
        check_finite_len("dynamics matrix F", &matrix, t * dx * (dx + du))?;
        check_finite_len("dynamics offset f", &offset, t * dx)?;
        check_finite_len("dynamics covariance", &covariance, t * dx * dx)?;
        Ok(LinearDynamics {
            horizon,
            state_dim,
            action_dim,
            matrix,
            offset,
            covariance,
        })
    }

    /// F_t, dX x (dX+dU) row-major.
    pub fn matrix_at(&self, t: usize) -> &[f64] {
        let n = self.state_dim * (self.state_dim + self.action_dim);
        &self.matrix[t * n..(t + 1) * n]
    }
    /// f_t.
    pub fn offset_at(&self, t: usize) -> &[f64] {
        &self.offset[t * self.state_dim..(t + 1) * self.state_dim]
    }
    /// Σ_t, dX x dX.
    pub fn covariance_at(&self, t: usize) -> &[f64] {
        let n = self.state_dim * self.state_dim;
        &self.covariance[t * n..(t + 1) * n]
    }
}
