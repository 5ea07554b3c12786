//! Multivariate Gaussians and their closed-form KL divergence:
//!
//! ```text
//! KL(N(m,S) ‖ N(μ,Σ)) = ½ [ tr(Σ⁻¹S) + (μ-m)ᵀΣ⁻¹(μ-m) - k + ln|Σ| - ln|S| ]
//! ```
//!
//! computed from Cholesky factors (Σ = L Lᵀ): tr(Σ⁻¹S) = ‖L⁻¹ L_S‖²_F and
//! (μ-m)ᵀΣ⁻¹(μ-m) = ‖L⁻¹(μ-m)‖², with no explicit inverse.

use crate::error::{check_finite, LfdError, Result};
use crate::kernels::dot;

/// Relative tolerance of the symmetry test on covariances.
const SYMMETRY_TOLERANCE: f64 = 1e-10;

/// A Gaussian N(mean, covariance) of dimension k with the lower Cholesky factor L of its
/// covariance (covariance = L Lᵀ) and ln|covariance|, computed once at construction.
#[derive(Debug, Clone, PartialEq)]
pub struct Gaussian {
    mean: Vec<f64>,
    covariance: Vec<f64>,
    chol_lower: Vec<f64>,
    log_det: f64,
}

impl Gaussian {
    /// A Gaussian from its mean (k) and covariance (k x k, row-major). Fails on wrong sizes,
    /// non-finite numbers, or a covariance that is not symmetric positive definite; `what`
    /// names the input in the error.
    pub fn new(what: &str, mean: Vec<f64>, covariance: Vec<f64>) -> Result<Gaussian> {
        let k = mean.len();
        if k == 0 {
            return Err(LfdError::shape(what, "a mean of positive length", 0));
        }
        if covariance.len() != k * k {
            return Err(LfdError::shape(
                &format!("{what} covariance"),
                format!("{k} x {k} = {} numbers", k * k),
                covariance.len(),
            ));
        }
        check_finite(&format!("{what} mean"), &mean)?;
        check_finite(&format!("{what} covariance"), &covariance)?;
        let mut chol_lower = vec![0.0; k * k];
        let log_det = cholesky_lower_checked(what, &covariance, k, &mut chol_lower)?;
        Ok(Gaussian {
            mean,
            covariance,
            chol_lower,
            log_det,
        })
    }

    /// k, the dimension.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }
    /// The mean.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }
    /// The covariance, k x k row-major.
    pub fn covariance(&self) -> &[f64] {
        &self.covariance
    }
    /// L with covariance = L Lᵀ, lower triangular, row-major.
    pub fn chol_lower(&self) -> &[f64] {
        &self.chol_lower
    }
    /// ln|covariance|.
    pub fn log_det(&self) -> f64 {
        self.log_det
    }

    /// KL(self ‖ other), the equation of the module doc. Fails if the dimensions differ.
    pub fn kl_to(&self, other: &Gaussian) -> Result<f64> {
        if self.dim() != other.dim() {
            return Err(LfdError::shape(
                "KL divergence operands",
                format!("equal dimensions ({})", self.dim()),
                other.dim(),
            ));
        }
        let mut work = vec![0.0; self.dim()];
        Ok(kl_factored(self, other, &mut work))
    }
}

/// KL(N(m,S) ‖ N(μ,Σ)) from plain arrays: m, μ of length k and S, Σ of k x k (row-major).
/// Typed errors for wrong shapes, non-finite numbers and non-SPD covariances.
pub fn gaussian_kl(m: &[f64], s: &[f64], mu: &[f64], sigma: &[f64]) -> Result<f64> {
    let p = Gaussian::new("KL first argument", m.to_vec(), s.to_vec())?;
    let q = Gaussian::new("KL second argument", mu.to_vec(), sigma.to_vec())?;
    p.kl_to(&q)
}

/// KL(p ‖ q) for factored Gaussians of equal dimension k; `work` holds k numbers.
pub(crate) fn kl_factored(p: &Gaussian, q: &Gaussian, work: &mut [f64]) -> f64 {
    let k = p.dim();
    let lq = &q.chol_lower;
    let lp = &p.chol_lower;
    // tr(Σ⁻¹S) = ‖L_q⁻¹ L_p‖²_F, one column of L_p at a time (column c is zero above row c).
    let mut trace = 0.0;
    for c in 0..k {
        let z = &mut work[..k];
        for i in 0..k {
            let mut v = if i >= c { lp[i * k + c] } else { 0.0 };
            for (j, zj) in z.iter().enumerate().take(i).skip(c) {
                v -= lq[i * k + j] * zj;
            }
            let zi = if i >= c { v / lq[i * k + i] } else { 0.0 };
            z[i] = zi;
            trace += zi * zi;
        }
    }
    // (μ-m)ᵀΣ⁻¹(μ-m) = ‖L_q⁻¹(μ-m)‖².
    let z = &mut work[..k];
    let mut mahalanobis = 0.0;
    for i in 0..k {
        let mut v = q.mean[i] - p.mean[i];
        for (j, zj) in z.iter().enumerate().take(i) {
            v -= lq[i * k + j] * zj;
        }
        z[i] = v / lq[i * k + i];
        mahalanobis += z[i] * z[i];
    }
    0.5 * (trace + mahalanobis - k as f64 + q.log_det - p.log_det)
}

/// Lower Cholesky factor of the symmetric matrix `a` (n x n) into `l`, returning ln|a|.
/// Fails, naming `what`, if `a` is not symmetric or not positive definite.
pub(crate) fn cholesky_lower_checked(
    what: &str,
    a: &[f64],
    n: usize,
    l: &mut [f64],
) -> Result<f64> {
    for i in 0..n {
        for j in 0..i {
            let (x, y) = (a[i * n + j], a[j * n + i]);
            if (x - y).abs() > SYMMETRY_TOLERANCE * (1.0 + x.abs().max(y.abs())) {
                return Err(LfdError::NotPositiveDefinite {
                    what: what.to_string(),
                    at: format!(": entries ({i},{j}) and ({j},{i}) differ"),
                });
            }
        }
    }
    cholesky_lower(a, n, l).ok_or_else(|| LfdError::NotPositiveDefinite {
        what: what.to_string(),
        at: String::new(),
    })
}

/// Lower Cholesky factor L (a = L Lᵀ) of the symmetric matrix `a` (n x n, row-major; only
/// its lower triangle is read) into `l`; returns ln|a|, or None if `a` is not positive
/// definite. The strict upper triangle of `l` is zeroed.
pub(crate) fn cholesky_lower(a: &[f64], n: usize, l: &mut [f64]) -> Option<f64> {
    l[..n * n].copy_from_slice(&a[..n * n]);
    cholesky_lower_in_place(l, n)
}

/// [`cholesky_lower`] overwriting `a` (its lower triangle) with L.
#[inline(always)] // so that it is compiled for the caller's SIMD level
pub(crate) fn cholesky_lower_in_place(a: &mut [f64], n: usize) -> Option<f64> {
    let mut log_det = 0.0;
    for i in 0..n {
        for j in 0..=i {
            let (row_i, row_j) = (i * n, j * n);
            let s = a[row_i + j] - dot(&a[row_i..row_i + j], &a[row_j..row_j + j]);
            if i == j {
                if !(s.is_finite() && s > 0.0) {
                    return None;
                }
                let d = s.sqrt();
                a[row_i + i] = d;
                log_det += 2.0 * d.ln();
            } else {
                // Times the reciprocal: 1/L_jj does not wait for s, so the division leaves
                // the dependency chain along the row.
                a[row_i + j] = s * (1.0 / a[row_j + j]);
            }
        }
        a[i * n + i + 1..(i + 1) * n].fill(0.0);
    }
    Some(log_det)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kl_of_one_dimensional_gaussians() {
        // KL(N(0,1) ‖ N(1,4)) = ½ [1/4 + 1/4 - 1 + ln 4].
        let kl = gaussian_kl(&[0.0], &[1.0], &[1.0], &[4.0]).unwrap();
        assert!((kl - 0.5 * (0.5 - 1.0 + 4f64.ln())).abs() < 1e-14);
    }

    #[test]
    fn kl_of_equal_gaussians_is_zero_and_positive_otherwise() {
        let s = [2.0, 0.3, 0.1, 0.3, 1.0, -0.2, 0.1, -0.2, 1.5];
        let m = [0.1, -0.4, 2.0];
        assert!(gaussian_kl(&m, &s, &m, &s).unwrap().abs() < 1e-13);
        let s2 = [1.0, 0.0, 0.0, 0.0, 2.0, 0.5, 0.0, 0.5, 1.0];
        assert!(gaussian_kl(&m, &s, &[0.0; 3], &s2).unwrap() > 0.0);
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        assert!(matches!(
            gaussian_kl(&[0.0, 0.0], &[1.0], &[0.0, 0.0], &[1.0, 0.0, 0.0, 1.0]),
            Err(LfdError::Shape { .. })
        ));
        assert!(matches!(
            gaussian_kl(&[f64::NAN], &[1.0], &[0.0], &[1.0]),
            Err(LfdError::NonFinite { .. })
        ));
        assert!(matches!(
            gaussian_kl(
                &[0.0, 0.0],
                &[1.0, 2.0, 2.0, 1.0],
                &[0.0; 2],
                &[1.0, 0.0, 0.0, 1.0]
            ),
            Err(LfdError::NotPositiveDefinite { .. })
        ));
        assert!(matches!(
            gaussian_kl(
                &[0.0, 0.0],
                &[1.0, 0.5, 0.0, 1.0],
                &[0.0; 2],
                &[1.0, 0.0, 0.0, 1.0]
            ),
            Err(LfdError::NotPositiveDefinite { .. })
        ));
        assert!(matches!(
            gaussian_kl(&[0.0], &[1.0], &[0.0, 0.0], &[1.0, 0.0, 0.0, 1.0]),
            Err(LfdError::Shape { .. })
        ));
    }
}
