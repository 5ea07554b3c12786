//! One rollout of a policy on an environment.

use serde::{Deserialize, Serialize};

use crate::error::{check_finite_len, LfdError, Result};

/// One rollout: states X [T, dX] and actions U [T, dU], time-major and flat, with the
/// condition it ran in and the seed that made it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    pub condition: usize,
    pub seed: u64,
    horizon: usize,
    state_dim: usize,
    action_dim: usize,
    states: Vec<f64>,
    actions: Vec<f64>,
}

impl Sample {
    /// A sample from flat time-major arrays; checks their sizes and that they are finite.
    pub fn new(
        condition: usize,
        seed: u64,
        state_dim: usize,
        action_dim: usize,
        states: Vec<f64>,
        actions: Vec<f64>,
    ) -> Result<Sample> {
        if state_dim == 0 || action_dim == 0 {
            return Err(LfdError::shape("sample dimensions", "positive", 0));
        }
        let horizon = states.len() / state_dim;
        check_finite_len("sample states", &states, horizon * state_dim)?;
        check_finite_len("sample actions", &actions, horizon * action_dim)?;
        Ok(Sample {
            condition,
            seed,
            horizon,
            state_dim,
            action_dim,
            states,
            actions,
        })
    }

    /// T, the number of time steps.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
    /// dX.
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }
    /// dU.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }
    /// x_t.
    pub fn state(&self, t: usize) -> &[f64] {
        &self.states[t * self.state_dim..(t + 1) * self.state_dim]
    }
    /// u_t.
    pub fn action(&self, t: usize) -> &[f64] {
        &self.actions[t * self.action_dim..(t + 1) * self.action_dim]
    }
    /// All states, [T, dX] flat.
    pub fn states(&self) -> &[f64] {
        &self.states
    }
    /// All actions, [T, dU] flat.
    pub fn actions(&self) -> &[f64] {
        &self.actions
    }
}
