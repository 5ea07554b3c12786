//! Fit of a joint Gaussian over points y = [y₁; y₂] under a Normal-inverse-Wishart prior,
//! conditioned to a linear-Gaussian map y₂ | y₁ (the reference's `gauss_fit_joint_prior`).
//! With N points of weights w_n (N is the number of points, not Σ w):
//!
//! ```text
//! μ̂ = Σ_n w_n y_n,   Ŝ = Σ_n w_n (y_n - μ̂)(y_n - μ̂)ᵀ
//! Σ = sym( N Ŝ + Φ + (N m / (N + m)) (μ̂ - μ₀)(μ̂ - μ₀)ᵀ ) / (N + n₀)  + Σ_reg
//! F = (Σ₁₁⁻¹ Σ₁₂)ᵀ,   f = μ̂₂ - F μ̂₁,   Σ₂|₁ = Σ₂₂ - F Σ₁₁ Fᵀ
//! ```
//!
//! The mean is the data mean, not pulled toward μ₀. Σ₁₁ = L Lᵀ is factored once; with
//! Z = L⁻¹ Σ₁₂, F = (L⁻ᵀ Z)ᵀ and Σ₂|₁ = Σ₂₂ - Zᵀ Z (symmetric by construction).

use crate::error::{check_finite, check_finite_len, LfdError, Result};
use crate::gaussian::cholesky_lower_in_place;

/// A Normal-inverse-Wishart prior (μ₀, Φ, m, n₀) over points of dimension D; Φ is already
/// multiplied by m, as the reference's priors return it.
#[derive(Debug, Clone, PartialEq)]
pub struct NiwPrior {
    pub mu0: Vec<f64>,
    pub phi: Vec<f64>,
    pub m: f64,
    pub n0: f64,
}

impl NiwPrior {
    /// The prior that adds nothing (Φ = 0, m = n₀ = 0): the fit is then the weighted
    /// empirical Gaussian.
    pub fn none(dim: usize) -> NiwPrior {
        NiwPrior {
            mu0: vec![0.0; dim],
            phi: vec![0.0; dim * dim],
            m: 0.0,
            n0: 0.0,
        }
    }

    /// D.
    pub fn dim(&self) -> usize {
        self.mu0.len()
    }
}

/// Σ_reg, the regulariser added to the posterior covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Regulariser<'a> {
    /// A full D x D matrix.
    Matrix(&'a [f64]),
    /// The constant added to every entry of the leading (conditioning) block, as the
    /// reference's dynamics fit does (`sig_reg[:dX+dU, :dX+dU] = regularization`).
    ConditioningBlockAllEntries(f64),
    /// The constant added to the diagonal of the leading (conditioning) block only.
    ConditioningBlockDiagonal(f64),
}

impl Regulariser<'_> {
    /// Σ_reg[a][b] for a point of dimension `dim` whose leading block has size `cond_dim`.
    fn entry(&self, a: usize, b: usize, dim: usize, cond_dim: usize) -> f64 {
        match *self {
            Regulariser::Matrix(m) => m[a * dim + b],
            Regulariser::ConditioningBlockAllEntries(c) if a < cond_dim && b < cond_dim => c,
            Regulariser::ConditioningBlockDiagonal(c) if a == b && a < cond_dim => c,
            _ => 0.0,
        }
    }
}

/// The linear-Gaussian conditional y₂ | y₁ ~ N(F y₁ + f, Σ₂|₁): F [d₂, d₁], f (d₂),
/// Σ₂|₁ [d₂, d₂], row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct ConditionalGaussian {
    pub gain: Vec<f64>,
    pub bias: Vec<f64>,
    pub covariance: Vec<f64>,
}

/// The fit of the module doc: `points` [N, D] (rows y_n), `weights` (N), the leading block
/// y₁ of size `cond_dim`. Fails on wrong sizes, non-finite numbers, or a Σ₁₁ that is not
/// positive definite.
pub fn gauss_fit_joint_prior(
    points: &[f64],
    weights: &[f64],
    prior: &NiwPrior,
    cond_dim: usize,
    regulariser: Regulariser<'_>,
) -> Result<ConditionalGaussian> {
    let dim = prior.dim();
    let n = weights.len();
    if n == 0 || dim == 0 || cond_dim == 0 || cond_dim >= dim {
        return Err(LfdError::shape(
            "joint Gaussian fit",
            "N > 0 points and 0 < cond_dim < D",
            format!("N={n}, cond_dim={cond_dim}, D={dim}"),
        ));
    }
    check_finite_len("fit points", points, n * dim)?;
    check_finite("fit weights", weights)?;
    check_finite_len("prior Phi", &prior.phi, dim * dim)?;
    check_finite("prior mu0", &prior.mu0)?;
    check_finite("prior m and n0", &[prior.m, prior.n0])?;
    if let Regulariser::Matrix(m) = regulariser {
        check_finite_len("regulariser", m, dim * dim)?;
    }
    let out_dim = dim - cond_dim;
    let mut ws = JointFitWorkspace::new(dim, cond_dim);
    let mut fit = ConditionalGaussian {
        gain: vec![0.0; out_dim * cond_dim],
        bias: vec![0.0; out_dim],
        covariance: vec![0.0; out_dim * out_dim],
    };
    ws.fit(
        points,
        weights,
        prior,
        PhiForm::Full,
        regulariser,
        &mut fit.gain,
        &mut fit.bias,
        &mut fit.covariance,
    )
    .map_err(|_| LfdError::NotPositiveDefinite {
        what: "conditioning block of the posterior covariance".into(),
        at: String::new(),
    })?;
    Ok(fit)
}

/// How a prior's Φ is stored for [`JointFitWorkspace::fit`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum PhiForm {
    /// The full matrix (symmetrised by the fit).
    Full,
    /// Only the lower triangle, already holding ½(Φ + Φᵀ).
    SymmetrisedLower,
}

/// Buffers of one joint fit, allocated once per call of a fit over many steps.
pub(crate) struct JointFitWorkspace {
    dim: usize,
    cond_dim: usize,
    mean: Vec<f64>,
    diff: Vec<f64>,
    /// Lower triangle of the symmetrised posterior covariance Σ (D x D).
    sigma: Vec<f64>,
    /// L with Σ₁₁ = L Lᵀ, d₁ x d₁.
    lower: Vec<f64>,
    /// Z = L⁻¹ Σ₁₂, then X = L⁻ᵀ Z = Fᵀ, d₁ x d₂.
    z: Vec<f64>,
}

/// Σ₁₁ was not positive definite.
pub(crate) struct NotPositiveDefinite;

impl JointFitWorkspace {
    pub(crate) fn new(dim: usize, cond_dim: usize) -> Self {
        let out = dim - cond_dim;
        JointFitWorkspace {
            dim,
            cond_dim,
            mean: vec![0.0; dim],
            diff: vec![0.0; dim],
            sigma: vec![0.0; dim * dim],
            lower: vec![0.0; cond_dim * cond_dim],
            z: vec![0.0; cond_dim * out],
        }
    }

    /// The fit of the module doc on checked inputs, into `gain`, `bias`, `covariance`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)] // so that it is compiled for the caller's SIMD level
    pub(crate) fn fit(
        &mut self,
        points: &[f64],
        weights: &[f64],
        prior: &NiwPrior,
        phi_form: PhiForm,
        regulariser: Regulariser<'_>,
        gain: &mut [f64],
        bias: &mut [f64],
        covariance: &mut [f64],
    ) -> std::result::Result<(), NotPositiveDefinite> {
        let (dim, d1) = (self.dim, self.cond_dim);
        let d2 = dim - d1;
        let n = weights.len();
        let nf = n as f64;
        // μ̂ and the lower triangle of N Ŝ.
        self.mean.fill(0.0);
        for (p, &w) in points.chunks_exact(dim).zip(weights) {
            for (m, &y) in self.mean.iter_mut().zip(p) {
                *m += w * y;
            }
        }
        let sigma = &mut self.sigma;
        sigma.fill(0.0);
        for (p, &w) in points.chunks_exact(dim).zip(weights) {
            for ((d, &y), &m) in self.diff.iter_mut().zip(p).zip(&self.mean) {
                *d = y - m;
            }
            let scale = nf * w;
            for a in 0..dim {
                let da = scale * self.diff[a];
                let row = &mut sigma[a * dim..a * dim + a + 1];
                for (s, &db) in row.iter_mut().zip(&self.diff[..=a]) {
                    *s += da * db;
                }
            }
        }
        // Σ = sym(N Ŝ + Φ + c δδᵀ) / (N + n₀) + Σ_reg, δ = μ̂ - μ₀ (lower triangle).
        let c = nf * prior.m / (nf + prior.m);
        let inv = 1.0 / (nf + prior.n0);
        for (d, (&m, &m0)) in self.diff.iter_mut().zip(self.mean.iter().zip(&prior.mu0)) {
            *d = m - m0;
        }
        let phi = &prior.phi;
        for a in 0..dim {
            let cda = c * self.diff[a];
            for b in 0..=a {
                let sym_phi = match phi_form {
                    PhiForm::Full => 0.5 * (phi[a * dim + b] + phi[b * dim + a]),
                    PhiForm::SymmetrisedLower => phi[a * dim + b],
                };
                sigma[a * dim + b] = (sigma[a * dim + b] + sym_phi + cda * self.diff[b]) * inv
                    + regulariser.entry(a, b, dim, d1);
            }
        }
        // Σ₁₁ = L Lᵀ.
        for a in 0..d1 {
            self.lower[a * d1..a * d1 + a + 1].copy_from_slice(&sigma[a * dim..a * dim + a + 1]);
        }
        cholesky_lower_in_place(&mut self.lower, d1).ok_or(NotPositiveDefinite)?;
        // Z = L⁻¹ Σ₁₂ (d₁ x d₂), forward substitution on whole rows: Σ₁₂[j][o] = Σ₂₁[o][j].
        let z = &mut self.z;
        for j in 0..d1 {
            for o in 0..d2 {
                z[j * d2 + o] = sigma[(d1 + o) * dim + j];
            }
            let (done, rest) = z.split_at_mut(j * d2);
            let row = &mut rest[..d2];
            for (k, zk) in done.chunks_exact(d2).enumerate() {
                let l = self.lower[j * d1 + k];
                for (r, &v) in row.iter_mut().zip(zk) {
                    *r -= l * v;
                }
            }
            let inv_diag = 1.0 / self.lower[j * d1 + j];
            row.iter_mut().for_each(|r| *r *= inv_diag);
        }
        // Σ₂|₁ = Σ₂₂ - Zᵀ Z, by rank-one updates on the lower triangle, then mirrored.
        for o in 0..d2 {
            covariance[o * d2..o * d2 + o + 1]
                .copy_from_slice(&sigma[(d1 + o) * dim + d1..(d1 + o) * dim + d1 + o + 1]);
        }
        for zj in z.chunks_exact(d2) {
            for o in 0..d2 {
                let c = zj[o];
                for (v, &zp) in covariance[o * d2..o * d2 + o + 1].iter_mut().zip(zj) {
                    *v -= c * zp;
                }
            }
        }
        for o in 0..d2 {
            for p in 0..o {
                covariance[p * d2 + o] = covariance[o * d2 + p];
            }
        }
        // X = L⁻ᵀ Z by back substitution on whole rows (in place), F = Xᵀ, f = μ̂₂ - F μ̂₁.
        for j in (0..d1).rev() {
            let (head, done) = z.split_at_mut((j + 1) * d2);
            let row = &mut head[j * d2..];
            for (k, xk) in done.chunks_exact(d2).enumerate() {
                let l = self.lower[(j + 1 + k) * d1 + j];
                for (r, &v) in row.iter_mut().zip(xk) {
                    *r -= l * v;
                }
            }
            let inv_diag = 1.0 / self.lower[j * d1 + j];
            row.iter_mut().for_each(|r| *r *= inv_diag);
        }
        bias.copy_from_slice(&self.mean[d1..]);
        for (j, xj) in z.chunks_exact(d2).enumerate() {
            let m = self.mean[j];
            for (o, (b, &x)) in bias.iter_mut().zip(xj).enumerate() {
                *b -= x * m;
                gain[o * d1 + j] = x;
            }
        }
        Ok(())
    }
}
