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
//! The mean is the data mean, not pulled toward μ₀. Σ₁₁ = Uᵀ U is factored once; with
//! Z = U⁻ᵀ Σ₁₂, F = (U⁻¹ Z)ᵀ and Σ₂|₁ = Σ₂₂ - Zᵀ Z (symmetric by construction).

use crate::error::{check_finite, check_finite_len, LfdError, Result};
use crate::kernels::{axpy, axpy_sum};

/// Pivots eliminated together: each later row takes the block's updates in one pass.
const PIVOT_BLOCK: usize = 8;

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
    let mut ws = JointFitWorkspace::new(dim, cond_dim, n);
    let scatter = ws.prior_scatter_mut();
    for a in 0..dim {
        let row = &mut scatter[packed_row_start(a, dim)..][..dim - a];
        for (b, s) in (a..dim).zip(row.iter_mut()) {
            *s = 0.5 * (prior.phi[a * dim + b] + prior.phi[b * dim + a]);
        }
    }
    let mut fit = ConditionalGaussian {
        gain: vec![0.0; out_dim * cond_dim],
        bias: vec![0.0; out_dim],
        covariance: vec![0.0; out_dim * out_dim],
    };
    ws.fit(
        points,
        weights,
        &prior.mu0,
        prior.m,
        prior.n0,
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

/// Entries in the upper triangle of a D x D matrix, D(D+1)/2.
pub(crate) fn packed_len(dim: usize) -> usize {
    dim * (dim + 1) / 2
}

/// Where row a of a packed upper triangle starts: the rows before it hold D, D-1, ...,
/// D-a+1 entries (row a holds columns a..D).
#[inline(always)]
pub(crate) fn packed_row_start(a: usize, dim: usize) -> usize {
    a * (2 * dim + 1 - a) / 2
}

/// P += Σ_r α_r x_r x_rᵀ on the packed upper triangle P (D x D) for the rows x_r of `xs`
/// [R, D] (R = `alphas.len()`).
#[inline(always)] // so that it is compiled for the caller's SIMD level
pub(crate) fn packed_rank_update(packed: &mut [f64], alphas: &[f64], xs: &[f64], dim: usize) {
    for a in 0..dim {
        let start = packed_row_start(a, dim);
        axpy_sum(&mut packed[start..start + dim - a], alphas.len(), |r| {
            let x = &xs[r * dim..(r + 1) * dim];
            (alphas[r] * x[a], &x[a..])
        });
    }
}

impl Regulariser<'_> {
    /// P += Σ_reg on the packed upper triangle P of a D x D matrix whose leading block has
    /// size `cond_dim` (a full matrix is read in its lower triangle, as it is added to the
    /// lower triangle of the symmetrised covariance).
    #[inline(always)]
    fn add_to_packed(&self, packed: &mut [f64], dim: usize, cond_dim: usize) {
        for a in 0..dim {
            let row = &mut packed[packed_row_start(a, dim)..][..dim - a];
            match *self {
                Regulariser::Matrix(m) => {
                    for (b, p) in (a..dim).zip(row.iter_mut()) {
                        *p += m[b * dim + a];
                    }
                }
                Regulariser::ConditioningBlockAllEntries(c) if a < cond_dim => {
                    row[..cond_dim - a].iter_mut().for_each(|p| *p += c);
                }
                Regulariser::ConditioningBlockDiagonal(c) if a < cond_dim => row[0] += c,
                _ => {}
            }
        }
    }
}

/// Buffers of one joint fit, allocated once per call of a fit over many steps.
pub(crate) struct JointFitWorkspace {
    dim: usize,
    cond_dim: usize,
    mean: Vec<f64>,
    /// The rows y_n - μ̂ (n < N), then δ = μ̂ - μ₀, [N + 1, D].
    diffs: Vec<f64>,
    /// Their coefficients N w_n and c in Σ.
    coefficients: Vec<f64>,
    /// The upper triangle of Σ packed by rows ([`packed_row_start`]); holds sym(Φ) on entry
    /// to [`JointFitWorkspace::fit`], then Σ, then its partial factor.
    packed: Vec<f64>,
    /// 1 / U_kk for the pivots k < d₁.
    inv_diag: Vec<f64>,
    /// Where row k < d₁ of U₁₂ starts in `packed`.
    u12_start: Vec<usize>,
}

/// Σ₁₁ was not positive definite.
pub(crate) struct NotPositiveDefinite;

impl JointFitWorkspace {
    /// Buffers for fits of up to `points` points of dimension `dim` conditioned on the
    /// leading `cond_dim` entries.
    pub(crate) fn new(dim: usize, cond_dim: usize, points: usize) -> Self {
        JointFitWorkspace {
            dim,
            cond_dim,
            mean: vec![0.0; dim],
            diffs: vec![0.0; (points + 1) * dim],
            coefficients: vec![0.0; points + 1],
            packed: vec![0.0; packed_len(dim)],
            inv_diag: vec![0.0; cond_dim],
            u12_start: (0..cond_dim)
                .map(|k| packed_row_start(k, dim) + cond_dim - k)
                .collect(),
        }
    }

    /// The packed upper triangle ([`packed_row_start`]) into which the caller writes the
    /// prior's symmetrised scatter sym(Φ) before each [`JointFitWorkspace::fit`].
    pub(crate) fn prior_scatter_mut(&mut self) -> &mut [f64] {
        &mut self.packed
    }

    /// The fit of the module doc on checked inputs, with the prior's sym(Φ) already in
    /// [`JointFitWorkspace::prior_scatter_mut`] and its μ₀, m, n₀ given, into `gain`,
    /// `bias`, `covariance`.
    ///
    /// Σ is assembled on its packed upper triangle ([`JointFitWorkspace::assemble_covariance`]),
    /// then the first d₁ pivots of Σ = Uᵀ U are eliminated in place
    /// ([`JointFitWorkspace::eliminate_pivots`]): the rows k < d₁ become U₁₁ and
    /// U₁₂ = U₁₁⁻ᵀ Σ₁₂ (= Z of the module doc) and the trailing block becomes
    /// Σ₂₂ - U₁₂ᵀ U₁₂ = Σ₂|₁. Then Fᵀ = U₁₁⁻¹ U₁₂ by back substitution on the rows of U₁₂
    /// ([`JointFitWorkspace::solve_gain_transpose`]), and F, f, Σ₂|₁ are read out
    /// ([`JointFitWorkspace::read_out`]).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)] // so that it is compiled for the caller's SIMD level
    pub(crate) fn fit(
        &mut self,
        points: &[f64],
        weights: &[f64],
        mu0: &[f64],
        m: f64,
        n0: f64,
        regulariser: Regulariser<'_>,
        gain: &mut [f64],
        bias: &mut [f64],
        covariance: &mut [f64],
    ) -> std::result::Result<(), NotPositiveDefinite> {
        self.assemble_covariance(points, weights, mu0, m, n0, regulariser);
        self.eliminate_pivots()?;
        self.solve_gain_transpose();
        self.read_out(gain, bias, covariance);
        Ok(())
    }

    /// Σ = (sym(Φ) + Σ_n N w_n (y_n - μ̂)(y_n - μ̂)ᵀ + c δδᵀ) / (N + n₀) + Σ_reg on the packed
    /// upper triangle, with μ̂ = Σ_n w_n y_n, c = N m / (N + m), δ = μ̂ - μ₀: the posterior
    /// (normal-inverse-Wishart) covariance of the module doc. Leaves μ̂ in `mean`.
    #[inline(always)]
    fn assemble_covariance(
        &mut self,
        points: &[f64],
        weights: &[f64],
        mu0: &[f64],
        m: f64,
        n0: f64,
        regulariser: Regulariser<'_>,
    ) {
        let (dim, d1) = (self.dim, self.cond_dim);
        let nf = weights.len() as f64;
        let packed = &mut self.packed;
        self.mean.fill(0.0);
        for (p, &w) in points.chunks_exact(dim).zip(weights) {
            axpy(&mut self.mean, w, p);
        }
        let n = weights.len();
        let (point_diffs, delta) = self.diffs[..(n + 1) * dim].split_at_mut(n * dim);
        for ((d, p), (coefficient, &w)) in point_diffs
            .chunks_exact_mut(dim)
            .zip(points.chunks_exact(dim))
            .zip(self.coefficients.iter_mut().zip(weights))
        {
            for ((d, &y), &mean) in d.iter_mut().zip(p).zip(&self.mean) {
                *d = y - mean;
            }
            *coefficient = nf * w;
        }
        for (d, (&mean, &m0)) in delta.iter_mut().zip(self.mean.iter().zip(mu0)) {
            *d = mean - m0;
        }
        self.coefficients[n] = nf * m / (nf + m);
        packed_rank_update(
            packed,
            &self.coefficients[..=n],
            &self.diffs[..(n + 1) * dim],
            dim,
        );
        let inv = 1.0 / (nf + n0);
        packed.iter_mut().for_each(|p| *p *= inv);
        regulariser.add_to_packed(packed, dim, d1);
    }

    /// Eliminate pivots k < d₁ of the packed Σ in place (right-looking, each update an axpy
    /// on a contiguous row): U_kk = √Σ_kk, U_k,k+1.. = Σ_k,k+1.. / U_kk, and every later row
    /// i loses U_ki U_k,i.. . By blocks of pivots: each row of the block first takes the
    /// terms of the block's earlier pivots in one pass and becomes a pivot row, then every
    /// row after the block takes the block's terms in one pass. The terms are applied in
    /// pivot order, so the rounding is that of one pivot at a time. Fails on a pivot that
    /// is not finite and positive (Σ₁₁ not positive definite).
    #[inline(always)]
    fn eliminate_pivots(&mut self) -> std::result::Result<(), NotPositiveDefinite> {
        let (dim, d1) = (self.dim, self.cond_dim);
        let packed = &mut self.packed;
        for k0 in (0..d1).step_by(PIVOT_BLOCK) {
            let k1 = (k0 + PIVOT_BLOCK).min(d1);
            let (block_start, block_end) = (packed_row_start(k0, dim), packed_row_start(k1, dim));
            for k in k0..k1 {
                let (done, row_k) = packed[block_start..block_end]
                    .split_at_mut(packed_row_start(k, dim) - block_start);
                let row_k = &mut row_k[..dim - k];
                axpy_sum(row_k, k - k0, |r| {
                    let j = k0 + r;
                    let row_j = &done[packed_row_start(j, dim) - block_start..];
                    (-row_j[k - j], &row_j[k - j..])
                });
                let pivot = row_k[0];
                // NaN and ±∞ fail `is_finite`, so they are rejected as well as a pivot <= 0.
                if !(pivot.is_finite() && pivot > 0.0) {
                    return Err(NotPositiveDefinite);
                }
                let u_kk = pivot.sqrt();
                let inv_kk = 1.0 / u_kk;
                self.inv_diag[k] = inv_kk;
                row_k[0] = u_kk;
                row_k[1..].iter_mut().for_each(|u| *u *= inv_kk);
            }
            // The block's rows from column k1 on, U_k,k1.. ; row i takes U_ki U_k,i.. from
            // offset i - k1 of each.
            let (head, tail) = packed.split_at_mut(block_end);
            let mut from_k1: [&[f64]; PIVOT_BLOCK] = [&[]; PIVOT_BLOCK];
            for (k, row) in (k0..k1).zip(from_k1.iter_mut()) {
                *row = &head[packed_row_start(k, dim) + (k1 - k)..packed_row_start(k + 1, dim)];
            }
            let mut rest = tail;
            for i in k1..dim {
                let (row_i, after) = rest.split_at_mut(dim - i);
                let offset = i - k1;
                axpy_sum(row_i, k1 - k0, |r| {
                    (-from_k1[r][offset], &from_k1[r][offset..])
                });
                rest = after;
            }
        }
        Ok(())
    }

    /// Fᵀ = U₁₁⁻¹ U₁₂ in place on the rows of U₁₂ (columns d₁.. of rows k < d₁), last row
    /// first: X_j = (U₁₂,j - Σ_{k>j} U_jk X_k) / U_jj.
    #[inline(always)]
    fn solve_gain_transpose(&mut self) {
        let (dim, d1) = (self.dim, self.cond_dim);
        let d2 = dim - d1;
        let packed = &mut self.packed;
        for j in (0..d1).rev() {
            let done_start = packed_row_start(j + 1, dim);
            let (head, done) = packed.split_at_mut(done_start);
            let (u_j, x_j) = head[packed_row_start(j, dim)..].split_at_mut(d1 - j);
            let u12_start = &self.u12_start[j + 1..];
            axpy_sum(x_j, d1 - j - 1, |r| {
                let x_k = &done[u12_start[r] - done_start..][..d2];
                (-u_j[r + 1], x_k)
            });
            x_j.iter_mut().for_each(|x| *x *= self.inv_diag[j]);
        }
    }

    /// F = Xᵀ, f = μ̂₂ - F μ̂₁, and Σ₂|₁ from the trailing block (mirrored to both triangles).
    #[inline(always)]
    fn read_out(&self, gain: &mut [f64], bias: &mut [f64], covariance: &mut [f64]) {
        let (dim, d1) = (self.dim, self.cond_dim);
        let d2 = dim - d1;
        let packed = &self.packed;
        bias.copy_from_slice(&self.mean[d1..]);
        for j in 0..d1 {
            let x_j = &packed[packed_row_start(j, dim) + d1 - j..][..d2];
            axpy(bias, -self.mean[j], x_j);
            for (o, &x) in x_j.iter().enumerate() {
                gain[o * d1 + j] = x;
            }
        }
        for o in 0..d2 {
            let row = &packed[packed_row_start(d1 + o, dim)..][..d2 - o];
            for (p, &v) in (o..d2).zip(row) {
                covariance[o * d2 + p] = v;
                covariance[p * d2 + o] = v;
            }
        }
    }
}
