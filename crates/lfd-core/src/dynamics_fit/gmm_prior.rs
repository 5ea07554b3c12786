//! The GMM dynamics prior (the reference's `DynamicsPriorGMM`): a Gaussian mixture over the
//! tuples y = [x_t, u_t, x_{t+1}] (t < T-1, point index n(T-1) + t) of a bounded history of
//! trajectories, used as a Normal-inverse-Wishart prior for the per-step fit.
//!
//! The history keeps the last `max_samples - 1` trajectories (the reference's `+1`); the
//! mixture has K = max(2, min(max_clusters, ⌊N(T-1) / min_samples_per_cluster⌋)) clusters.

use crate::error::{LfdError, Result};
use crate::gmm::{Gmm, GmmInit};
use crate::joint_gaussian_fit::NiwPrior;
use crate::trajectory_batch::TrajectoryBatch;

/// Hyperparameters of a GMM prior (the reference's defaults in [`Default`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GmmPriorConfig {
    pub min_samples_per_cluster: usize,
    pub max_clusters: usize,
    /// Bound on the trajectory history (see each prior for how it is applied).
    pub max_samples: usize,
    /// s, the multiplier of m, n₀ and Φ.
    pub strength: f64,
    /// EM iteration limit.
    pub max_iterations: usize,
}

impl Default for GmmPriorConfig {
    fn default() -> Self {
        GmmPriorConfig {
            min_samples_per_cluster: 20,
            max_clusters: 50,
            max_samples: 20,
            strength: 1.0,
            max_iterations: 100,
        }
    }
}

impl GmmPriorConfig {
    /// K = max(2, min(max_clusters, ⌊points / min_samples_per_cluster⌋)).
    pub fn cluster_count(&self, points: usize) -> usize {
        (points / self.min_samples_per_cluster.max(1))
            .min(self.max_clusters)
            .max(2)
    }

    pub(crate) fn validate(&self) -> Result<()> {
        if self.max_samples == 0
            || self.max_clusters == 0
            || self.strength.is_nan()
            || self.strength <= 0.0
        {
            return Err(LfdError::InvalidParameter {
                what: "GMM prior config".into(),
                reason: "max_samples and max_clusters must be positive, strength > 0".into(),
            });
        }
        Ok(())
    }
}

/// The GMM dynamics prior of the module doc.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DynamicsPriorGmm {
    config: GmmPriorConfig,
    history: Option<TrajectoryBatch>,
    gmm: Option<Gmm>,
}

impl DynamicsPriorGmm {
    /// An empty prior.
    pub fn new(config: GmmPriorConfig) -> Result<DynamicsPriorGmm> {
        config.validate()?;
        Ok(DynamicsPriorGmm {
            config,
            history: None,
            gmm: None,
        })
    }

    /// Adds the trajectories to the history (trimmed to the last `max_samples - 1`) and
    /// refits the mixture: warm start when K is unchanged, else a new EM from `init` (whose
    /// assignment, if given, indexes the points n(T-1) + t of the trimmed history).
    pub fn update(&mut self, batch: &TrajectoryBatch, init: GmmInit<'_>) -> Result<()> {
        if batch.horizon() < 2 {
            return Err(LfdError::shape(
                "dynamics prior trajectories",
                "T >= 2",
                batch.horizon(),
            ));
        }
        let keep = self.config.max_samples.saturating_sub(1);
        let history = match &self.history {
            None => batch.last(keep),
            Some(h) => h.appended_bounded(batch, keep)?,
        };
        let points = transition_points(&history);
        let dim = 2 * history.state_dim() + history.action_dim();
        let count = points.len() / dim;
        let clusters = self.config.cluster_count(count);
        Gmm::fit_or_update(
            &mut self.gmm,
            &points,
            dim,
            clusters,
            init,
            self.config.max_iterations,
        )?;
        self.history = Some(history);
        Ok(())
    }

    /// The fitted mixture, once [`DynamicsPriorGmm::update`] ran.
    pub fn gmm(&self) -> Option<&Gmm> {
        self.gmm.as_ref()
    }

    /// The trajectories the mixture was fitted on.
    pub fn history(&self) -> Option<&TrajectoryBatch> {
        self.history.as_ref()
    }

    /// The prior's hyperparameters.
    pub fn config(&self) -> &GmmPriorConfig {
        &self.config
    }

    /// The NIW prior for query points [M, 2dX+dU] (the reference's `eval`).
    pub fn eval(&self, points: &[f64]) -> Result<NiwPrior> {
        self.fitted()?.niw_prior(points, self.config.strength)
    }

    /// The prior for the initial state: μ₀ = mean of x_0, Φ = diag(var(x_0)) dX s,
    /// m = n₀ = dX s (variances with divisor N).
    pub fn initial_state(&self) -> Result<NiwPrior> {
        self.fitted()?;
        let h = self.history.as_ref().ok_or_else(not_fitted)?;
        let (n, dx) = (h.count(), h.state_dim());
        let mut mu0 = vec![0.0; dx];
        for i in 0..n {
            for (m, &x) in mu0.iter_mut().zip(h.state(i, 0)) {
                *m += x / n as f64;
            }
        }
        let scale = dx as f64 * self.config.strength;
        let mut phi = vec![0.0; dx * dx];
        for a in 0..dx {
            let var: f64 = (0..n)
                .map(|i| (h.state(i, 0)[a] - mu0[a]).powi(2))
                .sum::<f64>()
                / n as f64;
            phi[a * dx + a] = var * scale;
        }
        Ok(NiwPrior {
            mu0,
            phi,
            m: scale,
            n0: scale,
        })
    }

    pub(crate) fn fitted(&self) -> Result<&Gmm> {
        self.gmm.as_ref().ok_or_else(not_fitted)
    }
}

fn not_fitted() -> LfdError {
    LfdError::InvalidParameter {
        what: "dynamics prior".into(),
        reason: "not fitted yet: call update first".into(),
    }
}

/// The tuples [x_t, u_t, x_{t+1}] of every trajectory, row n(T-1) + t.
pub(crate) fn transition_points(batch: &TrajectoryBatch) -> Vec<f64> {
    let (n, t_len) = (batch.count(), batch.horizon());
    let dim = 2 * batch.state_dim() + batch.action_dim();
    let mut points = Vec::with_capacity(n * (t_len - 1) * dim);
    for i in 0..n {
        for t in 0..t_len - 1 {
            points.extend_from_slice(batch.state(i, t));
            points.extend_from_slice(batch.action(i, t));
            points.extend_from_slice(batch.state(i, t + 1));
        }
    }
    points
}
