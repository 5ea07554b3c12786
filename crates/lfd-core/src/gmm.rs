//! Gaussian mixture model fitted by EM exactly as the reference's `GMM` (cbfinn/gps
//! `python/gps/utility/gmm.py`, `init_sequential=False`, `eigreg=False`, `warmstart=True`),
//! and its use as a Normal-inverse-Wishart prior (`GMM.inference` with the priors' strength).
//!
//! Initialisation (new model or a changed K): a hard assignment c_n of every point; cluster
//! mean = mean of its points, covariance = (1/K) Σ_{c_n=k} (y_n - μ_k)(y_n - μ_k)ᵀ + 2·10⁻⁶ I,
//! mass 1/K, and N (the point count the prior uses) is set here only.
//!
//! Each EM iteration, with log-likelihoods ℓ_nk = ln π_k + ln N(y_n; μ_k, Σ_k) in log space:
//! ll = Σ_n ln Σ_k exp ℓ_nk; stop if ll < ll_prev or |ll - ll_prev| < 10⁻⁵ ll_prev; then
//! r_nk = ℓ_nk - lse_k ℓ_nk, ln π_k = lse_n r_nk normalised, ŵ_nk = exp(r_nk - lse_n r_nk)
//! (set to 1/N for clusters with π_k < 10⁻⁴/K), μ_k = Σ_n ŵ_nk y_n and
//! Σ_k = sym(Σ_n ŵ_nk y_n y_nᵀ - μ_k μ_kᵀ) + 10⁻⁶ I.
//!
//! Prior from query points q_1..q_M: w_k = (1/M) Σ_m p(k | q_m), μ₀ = Σ_k w_k μ_k,
//! Φ = s Σ_k w_k (Σ_k + (μ_k - μ₀) μ_kᵀ), m = s, n₀ = s (N - 2 - D) / N (s the strength).

use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{MatMut, MatRef, Par};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::{check_finite, check_finite_len, LfdError, Result};
use crate::gaussian::cholesky_lower;
use crate::joint_gaussian_fit::{packed_len, packed_rank_update, packed_row_start, NiwPrior};
use crate::kernels::{axpy, axpy_sum, dot};

/// Points per block of the E-step's triangular solves: every cluster's L is applied to this
/// many points at once (faer's blocked solve runs near matrix-product speed from a few
/// dozen right-hand sides on).
const SOLVE_BLOCK: usize = 128;

/// How EM starts when the model is new or the number of clusters changed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GmmInit<'a> {
    /// A given hard assignment: cluster index of every point (each cluster needs a point).
    Assignment(&'a [usize]),
    /// A balanced random assignment (point n to cluster π(n) mod K for a random permutation
    /// π) drawn from ChaCha8 seeded with this value.
    Seeded(u64),
}

/// Why EM stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum EmStop {
    /// |ll - ll_prev| < 10⁻⁵ ll_prev.
    Converged,
    /// ll < ll_prev.
    LikelihoodDecreased,
    /// The iteration limit was reached.
    MaxIterations,
}

/// A fitted mixture of K Gaussians in dimension D, with each covariance's Cholesky factor.
///
/// Serialised compactly, and read back bit for bit:
/// - without the Cholesky factors and normalisers: they are a function of the covariances
///   (`factor`, run after every change of them), so deserialising recomputes them, the same
///   bits (same code, same input). Stored, they were as large as the covariances.
/// - the covariances, when every one is exactly symmetric (EM symmetrises them, and the
///   initial ones are sums of outer products), as `covariances_upper`: per cluster the upper
///   triangle with the diagonal, row by row (Σ₀₀, Σ₀₁, .., Σ₀,D-1, Σ₁₁, ..), K·D(D+1)/2
///   numbers instead of K·D²; otherwise in full as `covariances` [K, D, D].
///
/// A serialised mixture of the earlier layout (`covariances` in full, with `chol_upper` and
/// `log_normaliser`: checkpoints of format 4) reads the same; its stored factors are ignored.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(try_from = "GmmParameters")]
pub struct Gmm {
    dim: usize,
    clusters: usize,
    point_count: usize,
    means: Vec<f64>,
    covariances: Vec<f64>,
    log_mass: Vec<f64>,
    mass: Vec<f64>,
    /// Lᵀ with Σ_k = L Lᵀ (upper triangular), [K, D, D].
    chol_upper: Vec<f64>,
    /// Σ ln diag L_k + ½ D ln 2π, the normaliser of cluster k's log-density.
    log_normaliser: Vec<f64>,
    em_updates: usize,
    stop: EmStop,
}

impl Gmm {
    /// Whether every covariance equals its transpose bit for bit.
    fn covariances_symmetric(&self) -> bool {
        let d = self.dim;
        self.covariances.chunks_exact(d * d).all(|c| {
            (0..d).all(|i| (0..i).all(|j| c[i * d + j].to_bits() == c[j * d + i].to_bits()))
        })
    }
}

impl serde::Serialize for Gmm {
    fn serialize<S: serde::Serializer>(
        &self,
        serializer: S,
    ) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        let d = self.dim;
        let mut out = serializer.serialize_struct("Gmm", 9)?;
        out.serialize_field("dim", &self.dim)?;
        out.serialize_field("clusters", &self.clusters)?;
        out.serialize_field("point_count", &self.point_count)?;
        out.serialize_field("means", &self.means)?;
        if self.covariances_symmetric() {
            let upper: Vec<f64> = self
                .covariances
                .chunks_exact(d * d)
                .flat_map(|c| (0..d).flat_map(move |i| c[i * d + i..(i + 1) * d].iter().copied()))
                .collect();
            out.serialize_field("covariances_upper", &upper)?;
        } else {
            out.serialize_field("covariances", &self.covariances)?;
        }
        out.serialize_field("log_mass", &self.log_mass)?;
        out.serialize_field("mass", &self.mass)?;
        out.serialize_field("em_updates", &self.em_updates)?;
        out.serialize_field("stop", &self.stop)?;
        out.end()
    }
}

/// What a serialised [`Gmm`] holds: everything but the Cholesky factors and normalisers,
/// the covariances in full or as upper triangles.
#[derive(serde::Deserialize)]
struct GmmParameters {
    dim: usize,
    clusters: usize,
    point_count: usize,
    means: Vec<f64>,
    covariances: Option<Vec<f64>>,
    covariances_upper: Option<Vec<f64>>,
    log_mass: Vec<f64>,
    mass: Vec<f64>,
    em_updates: usize,
    stop: EmStop,
}

impl TryFrom<GmmParameters> for Gmm {
    type Error = LfdError;

    /// Checks the lengths (means [K, D], covariances [K, D, D], K masses and ln masses) and
    /// recomputes the factors; a covariance that is not positive definite is an error.
    fn try_from(p: GmmParameters) -> Result<Gmm> {
        let (k, d) = (p.clusters, p.dim);
        let sizes = (
            k.checked_mul(d),
            d.checked_mul(d).and_then(|dd| k.checked_mul(dd)),
        );
        let (Some(kd), Some(kdd)) = sizes else {
            return Err(LfdError::shape(
                "mixture dimensions",
                "K·D² that fits in memory",
                format!("K={k}, D={d}"),
            ));
        };
        let packed = d * (d + 1) / 2;
        let covariances = match (p.covariances, p.covariances_upper) {
            (Some(full), None) => full,
            (None, Some(upper)) => {
                if upper.len() != k * packed {
                    return Err(LfdError::shape(
                        "mixture covariances_upper",
                        format!("{} numbers (K={k}, D={d})", k * packed),
                        upper.len(),
                    ));
                }
                let mut full = vec![0.0; kdd];
                for (c, tri) in full.chunks_exact_mut(d * d).zip(upper.chunks_exact(packed)) {
                    let mut next = tri.iter();
                    for i in 0..d {
                        for j in i..d {
                            let v = *next.next().expect("D(D+1)/2 numbers per cluster");
                            c[i * d + j] = v;
                            c[j * d + i] = v;
                        }
                    }
                }
                full
            }
            _ => {
                return Err(LfdError::shape(
                    "mixture covariances",
                    "one of `covariances` and `covariances_upper`",
                    "both or neither",
                ))
            }
        };
        let lengths = [
            ("mixture means", p.means.len(), kd),
            ("mixture covariances", covariances.len(), kdd),
            ("mixture ln masses", p.log_mass.len(), k),
            ("mixture masses", p.mass.len(), k),
        ];
        for (what, got, want) in lengths {
            if got != want {
                return Err(LfdError::shape(
                    what,
                    format!("{want} numbers (K={k}, D={d})"),
                    format!("{got}"),
                ));
            }
        }
        let mut gmm = Gmm {
            dim: d,
            clusters: k,
            point_count: p.point_count,
            means: p.means,
            covariances,
            log_mass: p.log_mass,
            mass: p.mass,
            chol_upper: vec![0.0; kdd],
            log_normaliser: vec![0.0; k],
            em_updates: p.em_updates,
            stop: p.stop,
        };
        gmm.factor()?;
        Ok(gmm)
    }
}

/// What evaluating the prior of the module doc at many subsets of one set of query points
/// q_1..q_N needs, computed once for the set (the per-step priors of the dynamics fit and
/// the policy linearisation): every point's cluster posterior
/// p(k | q_n) = exp(ℓ_nk - lse_k ℓ_nk) and every cluster's second moment
/// A_k = sym(Σ_k) + μ_k μ_kᵀ. For a subset of M points, w_k = (1/M) Σ_m p(k | q_m) and, as
/// Σ_k w_k μ_k = μ₀,
///
/// ```text
/// ½(Φ + Φᵀ) = s (Σ_k w_k A_k - μ₀ μ₀ᵀ)
/// ```
///
/// so that one subset's Φ costs K scaled additions of packed triangles and one rank-one
/// update, and its E-step is a look-up.
pub(crate) struct MixturePriorPlan<'a> {
    gmm: &'a Gmm,
    strength: f64,
    /// p(k | q_n), [N, K].
    posterior: Vec<f64>,
    /// A_k as packed upper triangles ([`packed_row_start`]), [K, D(D+1)/2].
    second_moments: Vec<f64>,
    /// w_k of the subset being evaluated.
    weights: Vec<f64>,
}

impl MixturePriorPlan<'_> {
    /// The prior of the subset `rows` (indices of the plan's query points, at least one):
    /// μ₀ into `mu0`, ½(Φ + Φᵀ) into `scatter` (packed upper triangle, D(D+1)/2 numbers);
    /// returns (m, n₀).
    #[inline(always)] // so that it is compiled for the caller's SIMD level
    pub(crate) fn eval_into(
        &mut self,
        rows: impl IntoIterator<Item = usize>,
        mu0: &mut [f64],
        scatter: &mut [f64],
    ) -> (f64, f64) {
        let gmm = self.gmm;
        let (d, k_len, s) = (gmm.dim, gmm.clusters, self.strength);
        self.weights.fill(0.0);
        let mut count = 0usize;
        for r in rows {
            axpy(
                &mut self.weights,
                1.0,
                &self.posterior[r * k_len..(r + 1) * k_len],
            );
            count += 1;
        }
        let inv_count = 1.0 / count as f64;
        self.weights.iter_mut().for_each(|w| *w *= inv_count);
        mu0.fill(0.0);
        for (k, &w) in self.weights.iter().enumerate() {
            axpy(mu0, w, &gmm.means[k * d..(k + 1) * d]);
        }
        let p = packed_len(d);
        scatter.fill(0.0);
        let (weights, second_moments) = (&self.weights, &self.second_moments);
        axpy_sum(scatter, k_len, |k| {
            (s * weights[k], &second_moments[k * p..(k + 1) * p])
        });
        packed_rank_update(scatter, &[-s], mu0, d);
        let n = gmm.point_count as f64;
        (s, (n - 2.0 - d as f64) / n * s)
    }
}

impl Gmm {
    /// EM of the module doc on `points` [N, dim] with K = `clusters`, from `init`.
    pub fn fit(
        points: &[f64],
        dim: usize,
        clusters: usize,
        init: GmmInit<'_>,
        max_iterations: usize,
    ) -> Result<Gmm> {
        let n = check_points(points, dim)?;
        let mut gmm = Gmm::initialise(points, n, dim, clusters, init)?;
        gmm.em(points, n, max_iterations)?;
        Ok(gmm)
    }

    /// Fits `model` to the points: [`Gmm::update`] when it holds a mixture of dimension
    /// `dim`, else a new [`Gmm::fit`]. The GMM priors of dynamics and policy both refit so.
    pub fn fit_or_update(
        model: &mut Option<Gmm>,
        points: &[f64],
        dim: usize,
        clusters: usize,
        init: GmmInit<'_>,
        max_iterations: usize,
    ) -> Result<()> {
        match model {
            Some(g) if g.dim() == dim => g.update(points, clusters, init, max_iterations),
            _ => {
                *model = Some(Gmm::fit(points, dim, clusters, init, max_iterations)?);
                Ok(())
            }
        }
    }

    /// Refits on new points: warm start from the current clusters if K is unchanged (N is
    /// then kept), otherwise a new initialisation from `init`.
    pub fn update(
        &mut self,
        points: &[f64],
        clusters: usize,
        init: GmmInit<'_>,
        max_iterations: usize,
    ) -> Result<()> {
        let n = check_points(points, self.dim)?;
        if clusters != self.clusters {
            *self = Gmm::initialise(points, n, self.dim, clusters, init)?;
        }
        self.em(points, n, max_iterations)
    }

    /// A mixture from its parameters: means [K, D], covariances [K, D, D] (SPD), ln masses
    /// (K of them), and the point count N used by the prior.
    pub fn from_parameters(
        dim: usize,
        point_count: usize,
        means: Vec<f64>,
        covariances: Vec<f64>,
        log_mass: Vec<f64>,
    ) -> Result<Gmm> {
        let clusters = log_mass.len();
        if dim == 0 || clusters == 0 || point_count == 0 {
            return Err(LfdError::shape(
                "mixture dimensions",
                "positive D, K, N",
                format!("D={dim}, K={clusters}, N={point_count}"),
            ));
        }
        check_finite_len("mixture means", &means, clusters * dim)?;
        check_finite_len("mixture covariances", &covariances, clusters * dim * dim)?;
        check_finite("mixture log masses", &log_mass)?;
        let mut gmm = Gmm {
            dim,
            clusters,
            point_count,
            means,
            covariances,
            mass: log_mass.iter().map(|l| l.exp()).collect(),
            log_mass,
            chol_upper: vec![0.0; clusters * dim * dim],
            log_normaliser: vec![0.0; clusters],
            em_updates: 0,
            stop: EmStop::MaxIterations,
        };
        gmm.factor()?;
        Ok(gmm)
    }

    /// D.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// K.
    pub fn clusters(&self) -> usize {
        self.clusters
    }
    /// N, the point count of the last initialisation (the prior's n₀ uses it).
    pub fn point_count(&self) -> usize {
        self.point_count
    }
    /// Means [K, D].
    pub fn means(&self) -> &[f64] {
        &self.means
    }
    /// Covariances [K, D, D].
    pub fn covariances(&self) -> &[f64] {
        &self.covariances
    }
    /// ln π_k.
    pub fn log_mass(&self) -> &[f64] {
        &self.log_mass
    }
    /// π_k.
    pub fn mass(&self) -> &[f64] {
        &self.mass
    }
    /// M-steps done by the last EM run.
    pub fn em_updates(&self) -> usize {
        self.em_updates
    }
    /// Why the last EM run stopped.
    pub fn em_stop(&self) -> EmStop {
        self.stop
    }

    /// The NIW prior of the module doc from query points [M, D] with strength s.
    pub fn niw_prior(&self, points: &[f64], strength: f64) -> Result<NiwPrior> {
        let m = check_points(points, self.dim)?;
        check_finite("prior strength", &[strength])?;
        let d = self.dim;
        let mut mu0 = vec![0.0; d];
        let mut scatter = vec![0.0; packed_len(d)];
        let (m_prior, n0) =
            self.prior_plan(points, strength)
                .eval_into(0..m, &mut mu0, &mut scatter);
        let mut phi = vec![0.0; d * d];
        for a in 0..d {
            let row = &scatter[packed_row_start(a, d)..][..d - a];
            for (b, &v) in (a..d).zip(row) {
                phi[a * d + b] = v;
                phi[b * d + a] = v;
            }
        }
        Ok(NiwPrior {
            mu0,
            phi,
            m: m_prior,
            n0,
        })
    }

    /// The [`MixturePriorPlan`] of checked query points [N, D] with strength s.
    pub(crate) fn prior_plan(&self, points: &[f64], strength: f64) -> MixturePriorPlan<'_> {
        let (d, k_len) = (self.dim, self.clusters);
        let mut posterior = vec![0.0; points.len() / d * k_len];
        self.log_observations(points, &mut vec![0.0; SOLVE_BLOCK * d], &mut posterior);
        for row in posterior.chunks_exact_mut(k_len) {
            let total = log_sum_exp(row);
            row.iter_mut().for_each(|v| *v = (*v - total).exp());
        }
        let p = packed_len(d);
        let mut second_moments = vec![0.0; k_len * p];
        for (k, a_k) in second_moments.chunks_exact_mut(p).enumerate() {
            let mu = &self.means[k * d..(k + 1) * d];
            let sigma = &self.covariances[k * d * d..(k + 1) * d * d];
            for a in 0..d {
                let row = &mut a_k[packed_row_start(a, d)..][..d - a];
                for (b, v) in (a..d).zip(row.iter_mut()) {
                    *v = 0.5 * (sigma[a * d + b] + sigma[b * d + a]) + mu[a] * mu[b];
                }
            }
        }
        MixturePriorPlan {
            gmm: self,
            strength,
            posterior,
            second_moments,
            weights: vec![0.0; k_len],
        }
    }

    /// ℓ_nk = ln π_k + ln N(y_n; μ_k, Σ_k) for every point (rows) and cluster (columns).
    /// The solves z = L_k⁻¹ (y_n - μ_k) run through faer's triangular solve for
    /// [`SOLVE_BLOCK`] points at a time, so that L is read once per block; `diff` holds
    /// `SOLVE_BLOCK * D` numbers.
    #[inline(always)] // so that it is compiled for the caller's SIMD level
    fn log_observations(&self, points: &[f64], diff: &mut [f64], log_obs: &mut [f64]) {
        let (d, k_len) = (self.dim, self.clusters);
        for (block, pts) in points.chunks(SOLVE_BLOCK * d).enumerate() {
            let m = pts.len() / d;
            let z = &mut diff[..m * d];
            for k in 0..k_len {
                let mu = &self.means[k * d..(k + 1) * d];
                let u = &self.chol_upper[k * d * d..(k + 1) * d * d];
                for (zp, p) in z.chunks_exact_mut(d).zip(pts.chunks_exact(d)) {
                    for ((zi, &y), &mi) in zp.iter_mut().zip(p).zip(mu) {
                        *zi = y - mi;
                    }
                }
                // L z = y - μ for the block's points at once (faer's SIMD triangular solve):
                // the rows of `z` are the columns of a column-major d x m right-hand side, and
                // Lᵀ stored row-major is L stored column-major.
                let lower = MatRef::from_row_major_slice(u, d, d).transpose();
                solve_lower_triangular_in_place(
                    lower,
                    MatMut::from_column_major_slice_mut(z, d, m),
                    Par::Seq,
                );
                for (p, zp) in z.chunks_exact(d).enumerate() {
                    log_obs[(block * SOLVE_BLOCK + p) * k_len + k] =
                        -0.5 * dot(zp, zp) - self.log_normaliser[k] + self.log_mass[k];
                }
            }
        }
    }

    /// The initialisation of the module doc: a hard assignment ([`initial_assignment`]),
    /// then each cluster's moments from its points ([`initial_moments`]), mass 1/K, and the
    /// Cholesky factors.
    fn initialise(
        points: &[f64],
        n: usize,
        dim: usize,
        clusters: usize,
        init: GmmInit<'_>,
    ) -> Result<Gmm> {
        if clusters == 0 || clusters > n {
            return Err(LfdError::InvalidParameter {
                what: "mixture clusters".into(),
                reason: format!("K = {clusters} must be between 1 and the {n} points"),
            });
        }
        let assignment = initial_assignment(n, clusters, init)?;
        let mut means = vec![0.0; clusters * dim];
        let mut covariances = vec![0.0; clusters * dim * dim];
        let mut diff = vec![0.0; dim];
        for k in 0..clusters {
            let members: Vec<&[f64]> = points
                .chunks_exact(dim)
                .zip(&assignment)
                .filter(|(_, &c)| c == k)
                .map(|(p, _)| p)
                .collect();
            if members.is_empty() {
                return Err(LfdError::InvalidParameter {
                    what: "initial cluster assignment".into(),
                    reason: format!("cluster {k} of {clusters} has no point"),
                });
            }
            initial_moments(
                &members,
                clusters,
                &mut means[k * dim..(k + 1) * dim],
                &mut covariances[k * dim * dim..(k + 1) * dim * dim],
                &mut diff,
            );
        }
        let log_mass = vec![(1.0 / clusters as f64).ln(); clusters];
        let mut gmm = Gmm {
            dim,
            clusters,
            point_count: n,
            means,
            covariances,
            mass: vec![1.0 / clusters as f64; clusters],
            log_mass,
            chol_upper: vec![0.0; clusters * dim * dim],
            log_normaliser: vec![0.0; clusters],
            em_updates: 0,
            stop: EmStop::MaxIterations,
        };
        gmm.factor()?;
        Ok(gmm)
    }

    /// Cholesky factors and log normalisers of every cluster covariance.
    fn factor(&mut self) -> Result<()> {
        let d = self.dim;
        let half_log_2pi = 0.5 * d as f64 * (2.0 * std::f64::consts::PI).ln();
        let mut lower = vec![0.0; d * d];
        for k in 0..self.clusters {
            let block = k * d * d..(k + 1) * d * d;
            let log_det = cholesky_lower(&self.covariances[block.clone()], d, &mut lower)
                .ok_or_else(|| LfdError::NotPositiveDefinite {
                    what: format!("covariance of mixture cluster {k}"),
                    at: String::new(),
                })?;
            let upper = &mut self.chol_upper[block];
            for i in 0..d {
                for j in 0..d {
                    upper[i * d + j] = lower[j * d + i];
                }
            }
            self.log_normaliser[k] = 0.5 * log_det + half_log_2pi;
        }
        Ok(())
    }

    /// The EM iterations of the module doc: the E-step ([`Gmm::e_step`]) and its stopping
    /// rule, then the M-step's masses and weights ([`Gmm::update_masses`]) and cluster
    /// moments ([`Gmm::refit_clusters`]), then the new Cholesky factors.
    fn em(&mut self, points: &[f64], n: usize, max_iterations: usize) -> Result<()> {
        let k_len = self.clusters;
        let mut log_obs = vec![0.0; n * k_len];
        let mut diff = vec![0.0; SOLVE_BLOCK * self.dim];
        let mut column = vec![0.0; n];
        let mut log_col = vec![0.0; k_len];
        let mut weights = vec![0.0; n * k_len];
        let mut prev_ll = f64::NEG_INFINITY;
        self.em_updates = 0;
        self.stop = EmStop::MaxIterations;
        for _ in 0..max_iterations {
            let ll = self.e_step(points, &mut diff, &mut log_obs);
            if ll < prev_ll {
                self.stop = EmStop::LikelihoodDecreased;
                break;
            }
            if (ll - prev_ll).abs() < 1e-5 * prev_ll {
                self.stop = EmStop::Converged;
                break;
            }
            prev_ll = ll;
            self.update_masses(&log_obs, &mut column, &mut log_col, &mut weights);
            self.refit_clusters(points, &weights);
            self.factor()?;
            self.em_updates += 1;
        }
        Ok(())
    }

    /// The E-step: ℓ_nk = ln π_k + ln N(y_n; μ_k, Σ_k), then each row normalised in place to
    /// the log responsibility r_nk = ℓ_nk - lse_k ℓ_nk. Returns the log-likelihood
    /// ll = Σ_n lse_k ℓ_nk (summed over n in order).
    fn e_step(&self, points: &[f64], diff: &mut [f64], log_obs: &mut [f64]) -> f64 {
        self.log_observations(points, diff, log_obs);
        let mut ll = 0.0;
        for row in log_obs.chunks_exact_mut(self.clusters) {
            let total = log_sum_exp(row);
            ll += total;
            row.iter_mut().for_each(|v| *v -= total);
        }
        ll
    }

    /// From the log responsibilities r_nk (`log_obs`): ln π_k = lse_n r_nk normalised over
    /// k, and the refit weights ŵ_nk = exp(r_nk - lse_n r_nk) into `weights`, set to 1/N
    /// for a cluster with π_k < 10⁻⁴/K (so that a vanishing cluster is refit on all points
    /// rather than on none). `column` [N] and `log_col` [K] are scratch.
    fn update_masses(
        &mut self,
        log_obs: &[f64],
        column: &mut [f64],
        log_col: &mut [f64],
        weights: &mut [f64],
    ) {
        let (n, k_len) = (column.len(), self.clusters);
        for (k, lc) in log_col.iter_mut().enumerate() {
            for (i, c) in column.iter_mut().enumerate() {
                *c = log_obs[i * k_len + k];
            }
            *lc = log_sum_exp(column);
            for i in 0..n {
                weights[i * k_len + k] = (log_obs[i * k_len + k] - *lc).exp();
            }
        }
        let total = log_sum_exp(log_col);
        for k in 0..k_len {
            self.log_mass[k] = log_col[k] - total;
            self.mass[k] = self.log_mass[k].exp();
            if self.mass[k] < 1e-4 / k_len as f64 {
                for i in 0..n {
                    weights[i * k_len + k] = 1.0 / n as f64;
                }
            }
        }
    }

    /// The M-step's moments: μ_k = Σ_n ŵ_nk y_n and
    /// Σ_k = sym(Σ_n ŵ_nk y_n y_nᵀ - μ_k μ_kᵀ) + 10⁻⁶ I, the ridge keeping Σ_k positive
    /// definite.
    fn refit_clusters(&mut self, points: &[f64], weights: &[f64]) {
        let (d, k_len) = (self.dim, self.clusters);
        for k in 0..k_len {
            let mu = &mut self.means[k * d..(k + 1) * d];
            mu.fill(0.0);
            for (i, p) in points.chunks_exact(d).enumerate() {
                let w = weights[i * k_len + k];
                for (m, &y) in mu.iter_mut().zip(p) {
                    *m += w * y;
                }
            }
            let sigma = &mut self.covariances[k * d * d..(k + 1) * d * d];
            sigma.fill(0.0);
            for (i, p) in points.chunks_exact(d).enumerate() {
                let w = weights[i * k_len + k];
                for a in 0..d {
                    let wa = w * p[a];
                    for (s, &yb) in sigma[a * d..(a + 1) * d].iter_mut().zip(p) {
                        *s += wa * yb;
                    }
                }
            }
            for a in 0..d {
                for b in 0..d {
                    sigma[a * d + b] -= mu[a] * mu[b];
                }
            }
            for a in 0..d {
                for b in 0..a {
                    let s = 0.5 * (sigma[a * d + b] + sigma[b * d + a]);
                    sigma[a * d + b] = s;
                    sigma[b * d + a] = s;
                }
                sigma[a * d + a] += 1e-6;
            }
        }
    }
}

/// The initial hard assignment c_n: the given one, or point n to cluster π(n) mod K for a
/// permutation π drawn by shuffling 0..N with ChaCha8 from the seed (balanced cluster sizes).
fn initial_assignment(n: usize, clusters: usize, init: GmmInit<'_>) -> Result<Vec<usize>> {
    match init {
        GmmInit::Assignment(a) => {
            if a.len() != n {
                return Err(LfdError::shape("initial cluster assignment", n, a.len()));
            }
            Ok(a.to_vec())
        }
        GmmInit::Seeded(seed) => {
            let mut order: Vec<usize> = (0..n).collect();
            order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
            let mut a = vec![0; n];
            for (position, &point) in order.iter().enumerate() {
                a[point] = position % clusters;
            }
            Ok(a)
        }
    }
}

/// One cluster's initial moments from its `members` into the zeroed `mu` and `sigma`:
/// μ_k = mean of the members, Σ_k = (1/K) Σ_{c_n=k} (y_n - μ_k)(y_n - μ_k)ᵀ + 2·10⁻⁶ I (the
/// reference's 1/K, not 1/N_k). `diff` [D] is scratch.
fn initial_moments(
    members: &[&[f64]],
    clusters: usize,
    mu: &mut [f64],
    sigma: &mut [f64],
    diff: &mut [f64],
) {
    let dim = mu.len();
    for p in members {
        for (m, &y) in mu.iter_mut().zip(*p) {
            *m += y;
        }
    }
    let count = members.len() as f64;
    mu.iter_mut().for_each(|m| *m /= count);
    for p in members {
        for ((d, &y), &m) in diff.iter_mut().zip(*p).zip(&*mu) {
            *d = y - m;
        }
        for a in 0..dim {
            for b in 0..dim {
                sigma[a * dim + b] += diff[a] * diff[b];
            }
        }
    }
    let inv_k = 1.0 / clusters as f64;
    sigma.iter_mut().for_each(|s| *s *= inv_k);
    for a in 0..dim {
        sigma[a * dim + a] += 2e-6;
    }
}

/// The number of points in `points` [N, dim]; fails unless N > 0, the size fits and every
/// number is finite.
fn check_points(points: &[f64], dim: usize) -> Result<usize> {
    if dim == 0 || points.is_empty() || !points.len().is_multiple_of(dim) {
        return Err(LfdError::shape(
            "mixture points",
            format!("a positive multiple of D = {dim} numbers"),
            points.len(),
        ));
    }
    check_finite("mixture points", points)?;
    Ok(points.len() / dim)
}

/// ln Σ exp(values), −∞ when every value is −∞.
pub(crate) fn log_sum_exp(values: &[f64]) -> f64 {
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return f64::NEG_INFINITY;
    }
    max + values.iter().map(|v| (v - max).exp()).sum::<f64>().ln()
}

#[cfg(test)]
mod serde_tests {
    use super::*;

    /// Two clusters in 3-D fitted to a spread of points.
    fn fitted() -> Gmm {
        let points: Vec<f64> = (0..60)
            .flat_map(|i| {
                let t = i as f64;
                [t.sin(), (0.3 * t).cos() + 0.01 * t, (t * t).sin() * 0.5]
            })
            .collect();
        Gmm::fit(&points, 3, 2, GmmInit::Seeded(7), 20).unwrap()
    }

    #[test]
    fn serialised_mixture_omits_the_factors_and_reads_back_equal() {
        let gmm = fitted();
        let value = serde_json::to_value(&gmm).unwrap();
        let map = value.as_object().unwrap();
        assert!(!map.contains_key("chol_upper") && !map.contains_key("log_normaliser"));
        // The symmetric covariances as upper triangles: 2 clusters x 6 numbers.
        assert!(!map.contains_key("covariances"));
        let upper = map["covariances_upper"].as_array().unwrap();
        assert_eq!(upper.len(), 12);
        assert_eq!(upper[1], serde_json::json!(gmm.covariances[1]));
        assert_eq!(upper[3], serde_json::json!(gmm.covariances[4]));
        let back: Gmm = serde_json::from_value(value.clone()).unwrap();
        // Bit for bit, the recomputed factors included.
        assert_eq!(back, gmm);
        assert!(back
            .chol_upper
            .iter()
            .zip(&gmm.chol_upper)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        // A mixture serialised with its factors and full covariances (checkpoint format 4)
        // reads the same.
        let mut with_factors = value;
        let map = with_factors.as_object_mut().unwrap();
        map.remove("covariances_upper");
        map.insert("covariances".into(), serde_json::json!(gmm.covariances));
        map.insert("chol_upper".into(), serde_json::json!(vec![0.0; 18]));
        map.insert("log_normaliser".into(), serde_json::json!([0.0, 0.0]));
        assert_eq!(serde_json::from_value::<Gmm>(with_factors).unwrap(), gmm);
    }

    #[test]
    fn a_mixture_with_an_asymmetric_covariance_is_serialised_in_full() {
        let mut gmm = fitted();
        gmm.covariances[1] += 1e-12;
        gmm.factor().unwrap();
        let value = serde_json::to_value(&gmm).unwrap();
        assert!(value.get("covariances_upper").is_none());
        assert_eq!(serde_json::from_value::<Gmm>(value).unwrap(), gmm);
    }

    #[test]
    fn serialised_mixture_of_wrong_lengths_or_not_positive_definite_is_an_error() {
        let value = serde_json::to_value(fitted()).unwrap();
        let mut short = value.clone();
        short["means"].as_array_mut().unwrap().pop();
        let error = serde_json::from_value::<Gmm>(short)
            .unwrap_err()
            .to_string();
        assert!(error.contains("mixture means"), "{error}");
        let mut short = value.clone();
        short["covariances_upper"].as_array_mut().unwrap().pop();
        let error = serde_json::from_value::<Gmm>(short)
            .unwrap_err()
            .to_string();
        assert!(error.contains("covariances_upper"), "{error}");
        let mut neither = value.clone();
        neither.as_object_mut().unwrap().remove("covariances_upper");
        let error = serde_json::from_value::<Gmm>(neither)
            .unwrap_err()
            .to_string();
        assert!(error.contains("both or neither"), "{error}");
        let mut indefinite = value;
        indefinite["covariances_upper"][0] = serde_json::json!(-1.0);
        let error = serde_json::from_value::<Gmm>(indefinite)
            .unwrap_err()
            .to_string();
        assert!(error.contains("cluster 0"), "{error}");
    }
}
