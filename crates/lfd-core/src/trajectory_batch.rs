//! N trajectories of equal horizon as dense arrays: states X [N, T, dX] and actions (or
//! policy mean actions) U [N, T, dU], the input of the dynamics fit and the policy
//! linearisation.

use crate::error::{check_finite_len, LfdError, Result};
use crate::sample::Sample;

/// States [N, T, dX] and actions [N, T, dU], flat and row-major.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrajectoryBatch {
    count: usize,
    horizon: usize,
    state_dim: usize,
    action_dim: usize,
    states: Vec<f64>,
    actions: Vec<f64>,
}

impl TrajectoryBatch {
    /// A batch from flat arrays; checks sizes and finiteness.
    pub fn new(
        count: usize,
        horizon: usize,
        state_dim: usize,
        action_dim: usize,
        states: Vec<f64>,
        actions: Vec<f64>,
    ) -> Result<TrajectoryBatch> {
        if count == 0 || horizon == 0 || state_dim == 0 || action_dim == 0 {
            return Err(LfdError::shape(
                "trajectory batch dimensions",
                "positive N, T, dX, dU",
                format!("N={count}, T={horizon}, dX={state_dim}, dU={action_dim}"),
            ));
        }
        check_finite_len("batch states X", &states, count * horizon * state_dim)?;
        check_finite_len("batch actions U", &actions, count * horizon * action_dim)?;
        Ok(TrajectoryBatch {
            count,
            horizon,
            state_dim,
            action_dim,
            states,
            actions,
        })
    }

    /// The batch of the samples' states and actions; all must have the same sizes.
    pub fn from_samples(samples: &[Sample]) -> Result<TrajectoryBatch> {
        let first = samples
            .first()
            .ok_or_else(|| LfdError::shape("samples", "at least one", 0))?;
        let (t, dx, du) = (first.horizon(), first.state_dim(), first.action_dim());
        let mut states = Vec::with_capacity(samples.len() * t * dx);
        let mut actions = Vec::with_capacity(samples.len() * t * du);
        for (i, s) in samples.iter().enumerate() {
            if (s.horizon(), s.state_dim(), s.action_dim()) != (t, dx, du) {
                return Err(LfdError::shape(
                    &format!("sample {i}"),
                    format!("T={t}, dX={dx}, dU={du} like sample 0"),
                    format!(
                        "T={}, dX={}, dU={}",
                        s.horizon(),
                        s.state_dim(),
                        s.action_dim()
                    ),
                ));
            }
            states.extend_from_slice(s.states());
            actions.extend_from_slice(s.actions());
        }
        TrajectoryBatch::new(samples.len(), t, dx, du, states, actions)
    }

    /// N.
    pub fn count(&self) -> usize {
        self.count
    }
    /// T.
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
    /// x_t of trajectory n.
    pub fn state(&self, n: usize, t: usize) -> &[f64] {
        let start = (n * self.horizon + t) * self.state_dim;
        &self.states[start..start + self.state_dim]
    }
    /// u_t of trajectory n.
    pub fn action(&self, n: usize, t: usize) -> &[f64] {
        let start = (n * self.horizon + t) * self.action_dim;
        &self.actions[start..start + self.action_dim]
    }
    /// X [N, T, dX].
    pub fn states(&self) -> &[f64] {
        &self.states
    }
    /// U [N, T, dU].
    pub fn actions(&self) -> &[f64] {
        &self.actions
    }

    /// The last `keep` trajectories of `self` followed by `newer` (at most `keep` in all),
    /// for the priors' bounded history. Fails if the sizes differ.
    pub(crate) fn appended_bounded(&self, newer: &TrajectoryBatch, keep: usize) -> Result<Self> {
        if (self.horizon, self.state_dim, self.action_dim)
            != (newer.horizon, newer.state_dim, newer.action_dim)
        {
            return Err(LfdError::shape(
                "new trajectories for the prior",
                format!(
                    "T={}, dX={}, dU={} like the history",
                    self.horizon, self.state_dim, self.action_dim
                ),
                format!(
                    "T={}, dX={}, dU={}",
                    newer.horizon, newer.state_dim, newer.action_dim
                ),
            ));
        }
        let total = self.count + newer.count;
        let start = total.saturating_sub(keep.max(1));
        let (sx, su) = (
            self.horizon * self.state_dim,
            self.horizon * self.action_dim,
        );
        let mut states = Vec::with_capacity((total - start) * sx);
        let mut actions = Vec::with_capacity((total - start) * su);
        for n in start..total {
            let (batch, i) = if n < self.count {
                (self, n)
            } else {
                (newer, n - self.count)
            };
            states.extend_from_slice(&batch.states[i * sx..(i + 1) * sx]);
            actions.extend_from_slice(&batch.actions[i * su..(i + 1) * su]);
        }
        Ok(TrajectoryBatch {
            count: total - start,
            horizon: self.horizon,
            state_dim: self.state_dim,
            action_dim: self.action_dim,
            states,
            actions,
        })
    }

    /// The last `keep` (at least one) trajectories of this batch.
    pub(crate) fn last(&self, keep: usize) -> TrajectoryBatch {
        let start = self.count.saturating_sub(keep.max(1));
        let (sx, su) = (
            self.horizon * self.state_dim,
            self.horizon * self.action_dim,
        );
        TrajectoryBatch {
            count: self.count - start,
            horizon: self.horizon,
            state_dim: self.state_dim,
            action_dim: self.action_dim,
            states: self.states[start * sx..].to_vec(),
            actions: self.actions[start * su..].to_vec(),
        }
    }
}
