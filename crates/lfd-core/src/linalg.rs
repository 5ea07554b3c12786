//! Small dense helpers on row-major slices, for the per-time-step matrices of the
//! controllers (dU x dU). Larger products go through faer.

use crate::error::{LfdError, Result};

/// Upper Cholesky factor R of the symmetric matrix `a` (n x n, row-major), `a = Rᵀ R`,
/// written into `r` (the strict lower triangle is zeroed). Reads only the upper triangle.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
pub fn cholesky_upper(a: &[f64], n: usize, r: &mut [f64]) -> Result<()> {
    r[..n * n].fill(0.0);
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= r[k * n + j] * r[k * n + j];
        }
        // NaN and ±∞ fail `is_finite`, so they are rejected as well as d <= 0.
        if !(d.is_finite() && d > 0.0) {
            return Err(LfdError::NotPositiveDefinite {
                what: "matrix".into(),
                at: format!(" (pivot {j})"),
            });
        }
        let d = d.sqrt();
        r[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[j * n + i];
            for k in 0..j {
                s -= r[k * n + j] * r[k * n + i];
            }
            r[j * n + i] = s / d;
        }
    }
    Ok(())
}

/// The inverse of `Rᵀ R` given the upper factor `r` (n x n), written into `inv`:
/// `inv = R⁻¹ R⁻ᵀ`. `work` holds n*n numbers.
#[inline(always)] // compiled at the SIMD level of the dispatching caller
pub fn inverse_from_upper_cholesky(r: &[f64], n: usize, work: &mut [f64], inv: &mut [f64]) {
    // work = R⁻¹ (upper triangular), by back substitution column by column.
    work[..n * n].fill(0.0);
    for j in 0..n {
        work[j * n + j] = 1.0 / r[j * n + j];
        for i in (0..j).rev() {
            let mut s = 0.0;
            for k in i + 1..=j {
                s += r[i * n + k] * work[k * n + j];
            }
            work[i * n + j] = -s / r[i * n + i];
        }
    }
    // inv_ij = Σ_{k >= max(i,j)} R⁻¹_ik R⁻¹_jk: the same products in the same order for
    // (i, j) and (j, i), so the lower triangle is the upper one mirrored.
    for i in 0..n {
        for j in i..n {
            let mut s = 0.0;
            for k in j..n {
                s += work[i * n + k] * work[j * n + k];
            }
            inv[i * n + j] = s;
            inv[j * n + i] = s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_and_inverse_of_spd() {
        let a = [4.0, 2.0, 0.4, 2.0, 3.0, 0.5, 0.4, 0.5, 2.0];
        let mut r = [0.0; 9];
        cholesky_upper(&a, 3, &mut r).unwrap();
        for i in 0..3 {
            for j in 0..3 {
                let s: f64 = (0..3).map(|k| r[k * 3 + i] * r[k * 3 + j]).sum();
                assert!((s - a[i * 3 + j]).abs() < 1e-12);
            }
        }
        let (mut w, mut inv) = ([0.0; 9], [0.0; 9]);
        inverse_from_upper_cholesky(&r, 3, &mut w, &mut inv);
        for i in 0..3 {
            for j in 0..3 {
                let s: f64 = (0..3).map(|k| a[i * 3 + k] * inv[k * 3 + j]).sum();
                assert!((s - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn cholesky_rejects_indefinite() {
        let a = [1.0, 2.0, 2.0, 1.0];
        let mut r = [0.0; 4];
        assert!(cholesky_upper(&a, 2, &mut r).is_err());
    }
}
