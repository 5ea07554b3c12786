//! Fit of a joint Gaussian over points y = [y₁; y₂] under a Normal-inverse-Wishart prior,
//! conditioned to a linear-Gaussian map y₂ | y₁ (the reference's `gauss_fit_joint_prior`).
//! With N points of weights w_n (N is the number of points, not Σ w):
//!
//!     μ̂ = Σ_n w_n y_n,   Ŝ = Σ_n w_n (y_n - μ̂)(y_n - μ̂)ᵀ
//!     Σ = sym( N Ŝ + Φ + (N m / (N + m)) (μ̂ - μ₀)(μ̂ - μ₀)ᵀ ) / (N + n₀)  + Σ_reg
//!     F = (Σ₁₁⁻¹ Σ₁₂)ᵀ,   f = μ̂₂ - F μ̂₁,   Σ₂|₁ = Σ₂₂ - F Σ₁₁ Fᵀ
//!
//! The mean is the data mean, not pulled toward μ₀. Σ₁₁ = L Lᵀ is factored once; with
//! Z = L⁻¹ Σ₁₂, F = (L⁻ᵀ Z)ᵀ and Σ₂|₁ = Σ₂₂ - Zᵀ Z (symmetric by construction).

use crate::error::{check_finite, check_finite_len, LfdError, Result};
use crate::gaussian::cholesky_lower_in_place;
use crate::kernels::dot;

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

/// The linear-Gaussian conditional y₂ | y₁ ~ N(F y₁ + f, Σ₂|₁): F [d₂, d₁], f [d₂],
/// Σ₂|₁ [d₂, d₂], row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct ConditionalGaussian {
    pub gain: Vec<f64>,
    pub bias: Vec<f64>,
    pub covariance: Vec<f64>,
}

/// The fit of the module doc: `points` [N, D] (rows y_n), `weights` [N], the leading block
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

/// Buffers of one joint fit, allocated once per call of a fit over many steps.
pub(crate) struct JointFitWorkspace {
    dim: usize,
    cond_dim: usize,
    mean: Vec<f64>,
    diff: Vec<f64>,
    /// Lower triangle of the symmetrised posterior covariance Σ (D x D).
    sigma: Vec<f64>,
    /// L with Σ₁₁ = L Lᵀ, and Lᵀ, both d₁ x d₁.
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// Zᵀ = (L⁻¹ Σ₁₂)ᵀ, d₂ x d₁.
    z_t: Vec<f64>,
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
            upper: vec![0.0; cond_dim * cond_dim],
            z_t: vec![0.0; out * cond_dim],
        }
    }

    /// The fit of the module doc on checked inputs, into `gain`, `bias`, `covariance`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn fit(
        &mut self,
        points: &[f64],
        weights: &[f64],
        prior: &NiwPrior,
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
                let sym_phi = 0.5 * (phi[a * dim + b] + phi[b * dim + a]);
                sigma[a * dim + b] = (sigma[a * dim + b] + sym_phi + cda * self.diff[b]) * inv
                    + regulariser.entry(a, b, dim, d1);
            }
        }
        // Σ₁₁ = L Lᵀ.
        for a in 0..d1 {
            self.lower[a * d1..a * d1 + a + 1].copy_from_slice(&sigma[a * dim..a * dim + a + 1]);
        }
        cholesky_lower_in_place(&mut self.lower, d1).ok_or(NotPositiveDefinite)?;
        for a in 0..d1 {
            for b in 0..d1 {
                self.upper[a * d1 + b] = self.lower[b * d1 + a];
            }
        }
        // Zᵀ rows: z_o = L⁻¹ Σ₁₂[:, o] = L⁻¹ (row o of Σ₂₁).
        for o in 0..d2 {
            let s21 = &sigma[(d1 + o) * dim..(d1 + o) * dim + d1];
            let z = &mut self.z_t[o * d1..(o + 1) * d1];
            for j in 0..d1 {
                let l_row = &self.lower[j * d1..j * d1 + j];
                z[j] = (s21[j] - dot(l_row, &z[..j])) / self.lower[j * d1 + j];
            }
        }
        // Σ₂|₁ = Σ₂₂ - Zᵀ Z.
        for o in 0..d2 {
            for p in 0..=o {
                let zo = &self.z_t[o * d1..(o + 1) * d1];
                let zp = &self.z_t[p * d1..(p + 1) * d1];
                let v = sigma[(d1 + o) * dim + d1 + p] - dot(zo, zp);
                covariance[o * d2 + p] = v;
                covariance[p * d2 + o] = v;
            }
        }
        // F rows: F[o] = L⁻ᵀ z_o (back substitution with Lᵀ); f = μ̂₂ - F μ̂₁.
        for o in 0..d2 {
            let z = &self.z_t[o * d1..(o + 1) * d1];
            let g = &mut gain[o * d1..(o + 1) * d1];
            for j in (0..d1).rev() {
                let u_row = &self.upper[j * d1 + j + 1..(j + 1) * d1];
                g[j] = (z[j] - dot(u_row, &g[j + 1..])) / self.upper[j * d1 + j];
            }
            let fm = dot(g, &self.mean[..d1]);
            bias[o] = self.mean[d1 + o] - fm;
        }
        Ok(())
    }
}
