//! The demonstrations as Gaussian targets on the object-centric state: demonstration i at
//! step t is d_i(x̄_t) = N(μ_it, Σ_i), with Σ_i factored once (Σ_i = L_i L_iᵀ) and its
//! precision Σ_i⁻¹ kept alongside.

use crate::demo::Demo;
use crate::error::{check_finite_len, LfdError, Result};
use crate::gaussian::{cholesky_lower_checked, Gaussian};
use crate::linalg::inverse_from_upper_cholesky;

/// D demonstrations over horizon T on an object-centric state of size k: means μ [T, D, k]
/// and per-demonstration tracking covariances Σ [D, k, k] with their precisions.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoTargets {
    horizon: usize,
    count: usize,
    object_dim: usize,
    means: Vec<f64>,
    covariances: Vec<f64>,
    precisions: Vec<f64>,
}

impl DemoTargets {
    /// Targets from flat arrays: `means` [T, D, k], `covariances` [D, k, k]. Fails on wrong
    /// sizes, non-finite numbers, or a Σ_i that is not symmetric positive definite.
    pub fn new(
        horizon: usize,
        count: usize,
        object_dim: usize,
        means: Vec<f64>,
        covariances: Vec<f64>,
    ) -> Result<DemoTargets> {
        let k = object_dim;
        if horizon == 0 || count == 0 || k == 0 {
            return Err(LfdError::shape(
                "demo target dimensions",
                "positive T, D, k",
                format!("T={horizon}, D={count}, k={k}"),
            ));
        }
        check_finite_len("demo target means", &means, horizon * count * k)?;
        check_finite_len("demo tracking covariances", &covariances, count * k * k)?;
        let mut precisions = vec![0.0; count * k * k];
        let (mut lower, mut upper, mut work) =
            (vec![0.0; k * k], vec![0.0; k * k], vec![0.0; k * k]);
        for i in 0..count {
            let block = i * k * k..(i + 1) * k * k;
            cholesky_lower_checked(
                &format!("tracking covariance of demonstration {i}"),
                &covariances[block.clone()],
                k,
                &mut lower,
            )?;
            for r in 0..k {
                for c in 0..k {
                    upper[r * k + c] = lower[c * k + r];
                }
            }
            inverse_from_upper_cholesky(&upper, k, &mut work, &mut precisions[block]);
        }
        Ok(DemoTargets {
            horizon,
            count,
            object_dim,
            means,
            covariances,
            precisions,
        })
    }

    /// Targets from demonstration files; all must have the same horizon and markers.
    pub fn from_demos(demos: &[Demo]) -> Result<DemoTargets> {
        let first = demos
            .first()
            .ok_or_else(|| LfdError::shape("demonstrations", "at least one", 0))?;
        let (horizon, k) = (first.horizon(), first.object_dim());
        for (i, d) in demos.iter().enumerate() {
            d.validate(None)?;
            if d.horizon() != horizon || d.object_dim() != k {
                return Err(LfdError::shape(
                    &format!("demonstration {i} (`{}`)", d.name),
                    format!("T={horizon}, dX̄={k} like demonstration 0"),
                    format!("T={}, dX̄={}", d.horizon(), d.object_dim()),
                ));
            }
        }
        let mut means = Vec::with_capacity(horizon * demos.len() * k);
        for t in 0..horizon {
            for d in demos {
                means.extend(d.object_state(t));
            }
        }
        let covariances = demos
            .iter()
            .flat_map(|d| d.tracking_covariance_flat())
            .collect();
        DemoTargets::new(horizon, demos.len(), k, means, covariances)
    }

    /// T.
    pub fn horizon(&self) -> usize {
        self.horizon
    }
    /// D, the number of demonstrations.
    pub fn count(&self) -> usize {
        self.count
    }
    /// k = dX̄.
    pub fn object_dim(&self) -> usize {
        self.object_dim
    }
    /// μ_it.
    pub fn mean(&self, t: usize, i: usize) -> &[f64] {
        let k = self.object_dim;
        let start = (t * self.count + i) * k;
        &self.means[start..start + k]
    }
    /// Σ_i, k x k.
    pub fn covariance(&self, i: usize) -> &[f64] {
        let n = self.object_dim * self.object_dim;
        &self.covariances[i * n..(i + 1) * n]
    }
    /// Σ_i⁻¹, k x k.
    pub fn precision(&self, i: usize) -> &[f64] {
        let n = self.object_dim * self.object_dim;
        &self.precisions[i * n..(i + 1) * n]
    }
    /// d_i(x̄_t) = N(μ_it, Σ_i).
    pub fn gaussian(&self, t: usize, i: usize) -> Result<Gaussian> {
        Gaussian::new(
            &format!("demonstration {i} at step {t}"),
            self.mean(t, i).to_vec(),
            self.covariance(i).to_vec(),
        )
    }
}
