//! Time-varying linear-Gaussian controllers: u_t = K_t x_t + k_t + e_t, e_t ~ N(0, Σ_t).

use serde::{Deserialize, Serialize};

use crate::error::{check_finite_len, LfdError, Result};
use crate::linalg::{cholesky_upper, inverse_from_upper_cholesky};

/// A linear-Gaussian controller over horizon T: gains K [T, dU, dX], biases k [T, dU] and
/// action covariances Σ [T, dU, dU], with the upper Cholesky factor R (Σ = Rᵀ R) and the
/// precision Σ⁻¹ kept consistent with Σ by construction (the fields are private).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinearGaussianController {
    horizon: usize,
    state_dim: usize,
    action_dim: usize,
    gain: Vec<f64>,
    bias: Vec<f64>,
    covariance: Vec<f64>,
    chol_covariance: Vec<f64>,
    precision: Vec<f64>,
}

impl LinearGaussianController {
    /// A controller from K, k and Σ; computes R and Σ⁻¹. Fails on wrong sizes, non-finite
    /// numbers or a Σ_t that is not symmetric positive definite.
    pub fn new(
        horizon: usize,
        state_dim: usize,
        action_dim: usize,
        gain: Vec<f64>,
        bias: Vec<f64>,
        covariance: Vec<f64>,
    ) -> Result<Self> {
        Self::new_inlined(horizon, state_dim, action_dim, gain, bias, covariance)
    }

    /// [`LinearGaussianController::new`] inlined into its caller, so that inside a SIMD
    /// dispatch (the η search builds one controller per trial) its checks, Cholesky factors
    /// and inverses are compiled for the dispatched instruction set. The same operations in
    /// the same order: the same numbers.
    #[inline(always)]
    pub(crate) fn new_inlined(
        horizon: usize,
        state_dim: usize,
        action_dim: usize,
        gain: Vec<f64>,
        bias: Vec<f64>,
        covariance: Vec<f64>,
    ) -> Result<Self> {
        let (t, dx, du) = (horizon, state_dim, action_dim);
        if t == 0 || du == 0 || dx == 0 {
            return Err(LfdError::shape(
                "controller dimensions",
                "positive T, dX, dU",
                format!("T={t}, dX={dx}, dU={du}"),
            ));
        }
        check_finite_len("controller gain K", &gain, t * du * dx)?;
        check_finite_len("controller bias k", &bias, t * du)?;
        check_finite_len("controller covariance", &covariance, t * du * du)?;
        let mut chol = vec![0.0; t * du * du];
        let mut precision = vec![0.0; t * du * du];
        let mut work = vec![0.0; du * du];
        for s in 0..t {
            let block = s * du * du..(s + 1) * du * du;
            let cov = &covariance[block.clone()];
            for i in 0..du {
                for j in 0..i {
                    let (a, b) = (cov[i * du + j], cov[j * du + i]);
                    if (a - b).abs() > 1e-10 * (1.0 + a.abs().max(b.abs())) {
                        return Err(LfdError::NotPositiveDefinite {
                            what: "controller covariance".into(),
                            at: format!(" at time step {s}: not symmetric"),
                        });
                    }
                }
            }
            cholesky_upper(cov, du, &mut chol[block.clone()]).map_err(|_| {
                LfdError::NotPositiveDefinite {
                    what: "controller covariance".into(),
                    at: format!(" at time step {s}"),
                }
            })?;
            inverse_from_upper_cholesky(&chol[block.clone()], du, &mut work, &mut precision[block]);
        }
        Ok(LinearGaussianController {
            horizon,
            state_dim,
            action_dim,
            gain,
            bias,
            covariance,
            chol_covariance: chol,
            precision,
        })
    }

    /// The open-loop controller K = 0, k = `mean`, Σ = `variance`·I at every step.
    pub fn open_loop(
        horizon: usize,
        state_dim: usize,
        mean: &[f64],
        variance: f64,
    ) -> Result<Self> {
        Self::open_loop_per_step(
            state_dim,
            &vec![mean.to_vec(); horizon],
            &vec![variance; horizon],
        )
    }

    /// The time-varying open-loop controller K_t = 0, k_t = `means[t]`, Σ_t = `variances[t]`·I;
    /// the horizon is the number of steps given.
    pub fn open_loop_per_step(
        state_dim: usize,
        means: &[Vec<f64>],
        variances: &[f64],
    ) -> Result<Self> {
        let horizon = means.len();
        let du = means.first().map_or(0, Vec::len);
        if variances.len() != horizon || means.iter().any(|m| m.len() != du) {
            return Err(LfdError::shape(
                "open-loop controller schedule",
                format!("{horizon} means of {du} actions and {horizon} variances"),
                format!(
                    "means of lengths {:?} and {} variances",
                    means.iter().map(Vec::len).collect::<Vec<_>>(),
                    variances.len()
                ),
            ));
        }
        if let Some(v) = variances.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            return Err(LfdError::InvalidParameter {
                what: "initial controller variance".into(),
                reason: format!("must be positive and finite, got {v}"),
            });
        }
        let mut cov = vec![0.0; horizon * du * du];
        for (s, &variance) in variances.iter().enumerate() {
            for i in 0..du {
                cov[s * du * du + i * du + i] = variance;
            }
        }
        Self::new(
            horizon,
            state_dim,
            du,
            vec![0.0; horizon * du * state_dim],
            means.concat(),
            cov,
        )
    }

    pub fn horizon(&self) -> usize {
        self.horizon
    }
    pub fn state_dim(&self) -> usize {
        self.state_dim
    }
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }
    /// K_t, dU x dX row-major.
    pub fn gain(&self, t: usize) -> &[f64] {
        let n = self.action_dim * self.state_dim;
        &self.gain[t * n..(t + 1) * n]
    }
    /// k_t.
    pub fn bias(&self, t: usize) -> &[f64] {
        &self.bias[t * self.action_dim..(t + 1) * self.action_dim]
    }
    /// Σ_t, dU x dU.
    pub fn covariance(&self, t: usize) -> &[f64] {
        let n = self.action_dim * self.action_dim;
        &self.covariance[t * n..(t + 1) * n]
    }
    /// R_t, the upper Cholesky factor of Σ_t (Σ_t = R_tᵀ R_t).
    pub fn chol_covariance(&self, t: usize) -> &[f64] {
        let n = self.action_dim * self.action_dim;
        &self.chol_covariance[t * n..(t + 1) * n]
    }
    /// Σ_t⁻¹.
    pub fn precision(&self, t: usize) -> &[f64] {
        let n = self.action_dim * self.action_dim;
        &self.precision[t * n..(t + 1) * n]
    }
    /// All gains, [T, dU, dX] flat.
    pub fn gains(&self) -> &[f64] {
        &self.gain
    }
    /// All biases, [T, dU] flat.
    pub fn biases(&self) -> &[f64] {
        &self.bias
    }
    /// All covariances, [T, dU, dU] flat.
    pub fn covariances(&self) -> &[f64] {
        &self.covariance
    }

    /// The action at step t for state x and standard-normal noise z: u = K x + k + Rᵀ z.
    pub fn act(&self, t: usize, x: &[f64], z: &[f64], u: &mut [f64]) {
        self.mean_action(t, x, u);
        let du = self.action_dim;
        let r = self.chol_covariance(t);
        for (i, ui) in u.iter_mut().enumerate().take(du) {
            // (Rᵀ z)_i = Σ_k R[k][i] z_k, R upper so k <= i.
            for (k, zk) in z.iter().enumerate().take(i + 1) {
                *ui += r[k * du + i] * zk;
            }
        }
    }

    /// The controller's mean action at step t: u = K x + k, without its noise.
    pub fn mean_action(&self, t: usize, x: &[f64], u: &mut [f64]) {
        let dx = self.state_dim;
        let gain = self.gain(t);
        for (i, (ui, b)) in u.iter_mut().zip(self.bias(t)).enumerate() {
            let mut s = *b;
            for (g, xv) in gain[i * dx..(i + 1) * dx].iter().zip(x) {
                s += g * xv;
            }
            *ui = s;
        }
    }
}

/// A controller run without its exploration noise (u = K x + k), as a [`crate::Policy`]:
/// what a deterministic copy of the controller, such as the policy's mean, can achieve.
pub struct NoiseFreeController<'a>(pub &'a LinearGaussianController);

impl crate::Policy for NoiseFreeController<'_> {
    fn act(&self, t: usize, state: &[f64], _noise: &[f64], action: &mut [f64]) {
        self.0.mean_action(t, state, action);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn open_loop_controller_is_consistent() {
        let c = LinearGaussianController::open_loop(3, 2, &[0.5, -0.5], 0.25).unwrap();
        assert_eq!(c.chol_covariance(1), &[0.5, 0.0, 0.0, 0.5]);
        assert_eq!(c.precision(2), &[4.0, 0.0, 0.0, 4.0]);
        let mut u = [0.0; 2];
        c.act(0, &[1.0, 1.0], &[2.0, 0.0], &mut u);
        assert_eq!(u, [1.5, -0.5]);
        c.mean_action(0, &[1.0, 1.0], &mut u);
        assert_eq!(u, [0.5, -0.5]);
    }

    #[test]
    fn a_per_step_open_loop_controller_changes_mean_and_variance_with_time() {
        let means = [vec![1.5, -1.0], vec![1.5, -1.0], vec![0.5, -1.0]];
        let c = LinearGaussianController::open_loop_per_step(4, &means, &[0.1, 0.1, 0.01]).unwrap();
        assert_eq!((c.horizon(), c.state_dim(), c.action_dim()), (3, 4, 2));
        assert_eq!(c.bias(1), &[1.5, -1.0]);
        assert_eq!(c.bias(2), &[0.5, -1.0]);
        assert_eq!(c.covariance(0), &[0.1, 0.0, 0.0, 0.1]);
        assert_eq!(c.covariance(2), &[0.01, 0.0, 0.0, 0.01]);
        assert!(c.gains().iter().all(|&k| k == 0.0));
        let constant = LinearGaussianController::open_loop(3, 4, &[0.5, -1.0], 0.01).unwrap();
        let per_step =
            LinearGaussianController::open_loop_per_step(4, &vec![vec![0.5, -1.0]; 3], &[0.01; 3]);
        assert_eq!(per_step.unwrap(), constant);
        for (means, variances) in [
            (&means[..], &[0.1, 0.1][..]),
            (&[vec![1.0], vec![1.0, 2.0]][..], &[0.1, 0.1][..]),
            (&means[..], &[0.1, 0.0, 0.1][..]),
            (&[][..], &[][..]),
        ] {
            assert!(LinearGaussianController::open_loop_per_step(4, means, variances).is_err());
        }
    }

    #[test]
    fn noise_free_controller_ignores_the_noise() {
        use crate::Policy;
        let gain = vec![1.0, 2.0, -1.0, 0.5];
        let c =
            LinearGaussianController::new(1, 2, 2, gain, vec![0.1, 0.2], vec![4.0, 1.0, 1.0, 2.0])
                .unwrap();
        let x = [0.3, -0.7];
        let (mut noisy, mut free) = ([0.0; 2], [0.0; 2]);
        c.act(0, &x, &[1.0, -2.0], &mut noisy);
        NoiseFreeController(&c).act(0, &x, &[1.0, -2.0], &mut free);
        let expected = [0.1 + 0.3 - 1.4, 0.2 - 0.3 - 0.35];
        for i in 0..2 {
            assert!((free[i] - expected[i]).abs() < 1e-12);
            assert!((noisy[i] - free[i]).abs() > 0.1);
        }
    }

    #[test]
    fn rejects_bad_covariance_and_nan() {
        let bad = LinearGaussianController::new(
            1,
            1,
            2,
            vec![0.0; 2],
            vec![0.0; 2],
            vec![1.0, 2.0, 2.0, 1.0],
        );
        assert!(matches!(bad, Err(LfdError::NotPositiveDefinite { .. })));
        let nan = LinearGaussianController::new(1, 1, 1, vec![f64::NAN], vec![0.0], vec![1.0]);
        assert!(matches!(nan, Err(LfdError::NonFinite { .. })));
        let short = LinearGaussianController::new(1, 1, 1, vec![], vec![0.0], vec![1.0]);
        assert!(matches!(short, Err(LfdError::Shape { .. })));
    }
}
