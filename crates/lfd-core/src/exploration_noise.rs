//! Temporally smoothed exploration noise for linear-Gaussian controllers, as in the public
//! GPS code's agents (`generate_noise` with `smooth_noise`, `smooth_noise_var`,
//! `smooth_noise_renormalize`), which the paper used for the bottle: "a Gaussian filter on the
//! noise generated in the controllers to be more temporally coherent".
//!
//! A whole episode's standard-normal sequence ε [T x dU] is drawn in advance; each action
//! dimension i is filtered over time with a Gaussian kernel of σ steps,
//!
//!   ε̃_ti = Σ_{j=-r..r} w_j ε_{refl(t+j), i},   w_j = exp(-j² / 2σ²) / Σ_l exp(-l² / 2σ²),
//!
//! with radius r = ⌊4σ + 0.5⌋ and `refl` the half-sample mirror at both ends
//! (… ε_1 ε_0 | ε_0 ε_1 … ε_{T-1} | ε_{T-1} ε_{T-2} …): scipy.ndimage.gaussian_filter with
//! its defaults mode='reflect' and truncate=4.0. When renormalising, each dimension is divided
//! by its standard deviation over the episode (population variance, as numpy's `var`, without
//! removing the mean), so that ε̃ has unit variance again: smoothing alone shrinks it to
//! Σ_j w_j². The controller then acts with u_t = K_t x_t + k_t + chol(Σ_t)ᵀ ε̃_t.
//!
//! Smoothed noise no longer matches the controller's per-step independent Gaussian, which the
//! trajectory optimisation assumes (the GPS code notes the same); it buys coherent motions.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::controller::LinearGaussianController;
use crate::environment::Policy;
use crate::error::{LfdError, Result};

/// scipy.ndimage's default `truncate`: the kernel reaches 4 standard deviations.
const TRUNCATE: f64 = 4.0;

/// How the exploration noise is smoothed over time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseSmoothing {
    /// σ of the Gaussian filter, in control steps; positive and finite.
    pub sigma_steps: f64,
    /// Rescale every action dimension to unit variance over the episode after filtering.
    pub renormalize: bool,
}

/// The normalised Gaussian kernel w_{-r..r} of σ steps (scipy's `_gaussian_kernel1d`).
fn gaussian_kernel(sigma: f64) -> Vec<f64> {
    let radius = (TRUNCATE * sigma + 0.5) as i64;
    let raw: Vec<f64> = (-radius..=radius)
        .map(|j| (-0.5 * (j * j) as f64 / (sigma * sigma)).exp())
        .collect();
    let total: f64 = raw.iter().sum();
    raw.iter().map(|w| w / total).collect()
}

/// The index of signal position `i` (any integer) under half-sample mirroring of a signal of
/// length `n`, which repeats with period 2n: 0..n-1 as is, then n-1..0, and so on.
fn reflect_index(i: i64, n: usize) -> usize {
    let period = 2 * n as i64;
    let m = i.rem_euclid(period);
    if m < n as i64 {
        m as usize
    } else {
        (period - 1 - m) as usize
    }
}

/// One signal filtered with the Gaussian kernel of σ steps, mode 'reflect', truncate 4
/// (scipy.ndimage.gaussian_filter1d's defaults). σ must be positive and finite.
pub fn gaussian_filter_reflect(signal: &[f64], sigma: f64) -> Vec<f64> {
    let kernel = gaussian_kernel(sigma);
    let radius = (kernel.len() / 2) as i64;
    (0..signal.len() as i64)
        .map(|t| {
            kernel
                .iter()
                .zip(-radius..=radius)
                .map(|(w, j)| w * signal[reflect_index(t + j, signal.len())])
                .sum()
        })
        .collect()
}

/// An episode's exploration noise [T x dU] (row-major, `noise[t * dU + i]`): standard-normal
/// draws from `seed` in time-major order, each dimension filtered over time with σ steps and,
/// if asked, renormalised to unit variance over the episode (see the module doc).
pub fn smoothed_noise(
    horizon: usize,
    action_dim: usize,
    smoothing: NoiseSmoothing,
    seed: u64,
) -> Result<Vec<f64>> {
    let sigma = smoothing.sigma_steps;
    if !(sigma > 0.0 && sigma.is_finite()) {
        return Err(LfdError::InvalidParameter {
            what: "sigma_steps".into(),
            reason: format!("must be positive and finite, got {sigma}"),
        });
    }
    if horizon < 2 || action_dim == 0 {
        return Err(LfdError::shape(
            "smoothed noise [T x dU]",
            "T >= 2 and dU >= 1",
            format!("{horizon} x {action_dim}"),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let raw: Vec<f64> = (0..horizon * action_dim)
        .map(|_| StandardNormal.sample(&mut rng))
        .collect();
    let mut noise = vec![0.0; raw.len()];
    for i in 0..action_dim {
        let column: Vec<f64> = raw.iter().skip(i).step_by(action_dim).copied().collect();
        let mut filtered = gaussian_filter_reflect(&column, sigma);
        if smoothing.renormalize {
            let scale = variance(&filtered).sqrt();
            filtered.iter_mut().for_each(|v| *v /= scale);
        }
        for (t, v) in filtered.into_iter().enumerate() {
            noise[t * action_dim + i] = v;
        }
    }
    Ok(noise)
}

/// Population variance (1/n Σ (x - x̄)²), numpy's `var`.
fn variance(values: &[f64]) -> f64 {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n
}

/// A controller that explores with a precomputed noise sequence instead of the environment's
/// per-step draws: u_t = K_t x_t + k_t + chol(Σ_t)ᵀ ε̃_t with ε̃ from [`smoothed_noise`].
pub struct PrecomputedNoiseController<'a> {
    controller: &'a LinearGaussianController,
    /// [T x dU], row-major.
    noise: Vec<f64>,
}

impl<'a> PrecomputedNoiseController<'a> {
    /// The controller with the episode's noise `noise` [T x dU] of the controller's shape.
    pub fn new(controller: &'a LinearGaussianController, noise: Vec<f64>) -> Result<Self> {
        let expected = controller.horizon() * controller.action_dim();
        if noise.len() != expected {
            return Err(LfdError::shape("precomputed noise", expected, noise.len()));
        }
        Ok(Self { controller, noise })
    }
}

impl Policy for PrecomputedNoiseController<'_> {
    fn act(&self, t: usize, state: &[f64], _noise: &[f64], action: &mut [f64]) {
        let du = self.controller.action_dim();
        let z = &self.noise[t * du..(t + 1) * du];
        self.controller.act(t, state, z, action);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn smoothing(sigma_steps: f64, renormalize: bool) -> NoiseSmoothing {
        NoiseSmoothing {
            sigma_steps,
            renormalize,
        }
    }

    /// Lag-1 autocorrelation of column i of a [T x dU] sequence.
    fn lag1_autocorrelation(noise: &[f64], du: usize, i: usize) -> f64 {
        let col: Vec<f64> = noise.iter().skip(i).step_by(du).copied().collect();
        let mean = col.iter().sum::<f64>() / col.len() as f64;
        let d: Vec<f64> = col.iter().map(|v| v - mean).collect();
        let num: f64 = d.windows(2).map(|w| w[0] * w[1]).sum();
        num / d.iter().map(|v| v * v).sum::<f64>()
    }

    #[test]
    fn kernel_has_scipys_radius_and_sums_to_one() {
        // radius = int(4σ + 0.5): σ = 1 → 4, σ = 2 → 8, σ = 0.6 → 2.
        for (sigma, radius) in [(1.0, 4), (2.0, 8), (0.6, 2)] {
            let k = gaussian_kernel(sigma);
            assert_eq!(k.len(), 2 * radius + 1, "σ = {sigma}");
            assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-14);
            let ratio = k[radius + 1] / k[radius];
            assert!((ratio - (-0.5 / (sigma * sigma)).exp()).abs() < 1e-14);
        }
    }

    #[test]
    fn filter_reflects_at_the_ends_and_keeps_constants() {
        let n = 20;
        let constant = gaussian_filter_reflect(&vec![3.0; n], 2.0);
        assert!(constant.iter().all(|v| (v - 3.0).abs() < 1e-13));
        let k = gaussian_kernel(1.0);
        // An impulse inside gives the kernel around it and nothing beyond the radius.
        let mut impulse = vec![0.0; n];
        impulse[10] = 1.0;
        let out = gaussian_filter_reflect(&impulse, 1.0);
        for (t, v) in out.iter().enumerate() {
            let expected = if (6..=14).contains(&t) {
                k[t + 4 - 10]
            } else {
                0.0
            };
            assert!((v - expected).abs() < 1e-15, "t = {t}");
        }
        // An impulse at the first sample also reaches t through its mirror image at -1:
        // out_t = w_t + w_{t+1}.
        let mut edge = vec![0.0; n];
        edge[0] = 1.0;
        let out = gaussian_filter_reflect(&edge, 1.0);
        for (t, v) in out.iter().enumerate().take(4) {
            assert!((v - (k[t + 4] + k[t + 5])).abs() < 1e-15, "t = {t}");
        }
        // Half-sample mirroring with period 2n, also for kernels longer than the signal.
        let idx: Vec<usize> = (-4..8).map(|i| reflect_index(i, 3)).collect();
        assert_eq!(idx, [2, 2, 1, 0, 0, 1, 2, 2, 1, 0, 0, 1]);
    }

    #[test]
    fn renormalised_noise_has_unit_variance_in_every_dimension() {
        let (horizon, du) = (60, 7);
        for sigma in [0.5, 2.0, 5.0] {
            let noise = smoothed_noise(horizon, du, smoothing(sigma, true), 11).unwrap();
            for i in 0..du {
                let col: Vec<f64> = noise.iter().skip(i).step_by(du).copied().collect();
                assert!((variance(&col) - 1.0).abs() < 1e-12, "σ = {sigma}, dim {i}");
            }
        }
        // Without renormalising, smoothing shrinks the variance well below 1.
        let raw = smoothed_noise(horizon, du, smoothing(5.0, false), 11).unwrap();
        let col: Vec<f64> = raw.iter().step_by(du).copied().collect();
        assert!(variance(&col) < 0.5, "{}", variance(&col));
    }

    #[test]
    fn autocorrelation_grows_with_sigma() {
        let (horizon, du, seeds) = (200, 3, 20);
        let mean_lag1 = |sigma: f64| {
            let mut total = 0.0;
            for seed in 0..seeds {
                let noise = smoothed_noise(horizon, du, smoothing(sigma, true), seed).unwrap();
                total += (0..du)
                    .map(|i| lag1_autocorrelation(&noise, du, i))
                    .sum::<f64>();
            }
            total / (seeds as f64 * du as f64)
        };
        // Filtered white noise has lag-1 autocorrelation Σ_j w_j w_{j+1} / Σ_j w_j² (away from
        // the ends; renormalising does not change it): 0.008, 0.78, 0.94, 0.98 for these σ.
        let theory = |sigma: f64| {
            let w = gaussian_kernel(sigma);
            let lagged: f64 = w.windows(2).map(|p| p[0] * p[1]).sum();
            lagged / w.iter().map(|v| v * v).sum::<f64>()
        };
        let sigmas = [0.3, 1.0, 2.0, 4.0];
        let rho: Vec<f64> = sigmas.iter().map(|&s| mean_lag1(s)).collect();
        for (&sigma, &r) in sigmas.iter().zip(&rho) {
            assert!(
                (r - theory(sigma)).abs() < 0.05,
                "σ = {sigma}: {r} against {}",
                theory(sigma)
            );
        }
        assert!(rho.windows(2).all(|w| w[1] > w[0]), "{rho:?}");
        assert!(rho[0].abs() < 0.1 && rho[3] > 0.9, "{rho:?}");
    }

    #[test]
    fn noise_is_a_function_of_the_seed() {
        let a = smoothed_noise(30, 2, smoothing(2.0, true), 5).unwrap();
        assert_eq!(a, smoothed_noise(30, 2, smoothing(2.0, true), 5).unwrap());
        assert_ne!(a, smoothed_noise(30, 2, smoothing(2.0, true), 6).unwrap());
    }

    #[test]
    fn rejects_bad_sigma_and_shapes() {
        for sigma in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let err = smoothed_noise(10, 2, smoothing(sigma, true), 1).unwrap_err();
            assert!(matches!(err, LfdError::InvalidParameter { .. }), "{sigma}");
        }
        assert!(smoothed_noise(1, 2, smoothing(1.0, true), 1).is_err());
        assert!(smoothed_noise(10, 0, smoothing(1.0, true), 1).is_err());
        let c = LinearGaussianController::open_loop(3, 2, &[0.0, 0.0], 1.0).unwrap();
        assert!(PrecomputedNoiseController::new(&c, vec![0.0; 5]).is_err());
    }

    #[test]
    fn wrapped_controller_uses_its_own_noise_and_ignores_the_environments() {
        let c = LinearGaussianController::open_loop(3, 2, &[0.5, -0.5], 0.25).unwrap();
        let noise = vec![0.0, 0.0, 2.0, -2.0, 0.0, 0.0];
        let wrapped = PrecomputedNoiseController::new(&c, noise).unwrap();
        let (mut u, mut expected) = ([0.0; 2], [0.0; 2]);
        wrapped.act(1, &[1.0, 1.0], &[9.0, 9.0], &mut u);
        c.act(1, &[1.0, 1.0], &[2.0, -2.0], &mut expected);
        assert_eq!(u, expected);
        assert_eq!(u, [1.5, -1.5]);
    }
}
