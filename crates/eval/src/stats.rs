//! Confidence intervals over training seeds and evaluation samples.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Bootstrap resamples per interval.
pub const RESAMPLES: usize = 2000;
/// The seed of the bootstrap's own generator: the report is a function of the measurements.
const BOOTSTRAP_SEED: u64 = 0x0b00_757a_2016;

/// A mean with its 95% confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Interval {
    pub mean: f64,
    pub low: f64,
    pub high: f64,
}

/// The mean over every seed's samples and its 95% two-level percentile-bootstrap interval.
///
/// `groups[s]` holds the samples of training seed s. Each of [`RESAMPLES`] resamples draws
/// as many seeds as there are, with replacement, then within each drawn seed as many of its
/// samples, with replacement, and takes the mean of everything drawn; the interval is the
/// 2.5th to 97.5th percentile of those means. Resampling seeds first keeps the spread between
/// trainings in the interval (two seeds that disagree widen it however many samples each has),
/// which a bootstrap over pooled samples would hide. With one seed it is the ordinary
/// bootstrap over that seed's samples. `None` when there is no sample or a value is not finite.
pub fn seed_sample_bootstrap(groups: &[Vec<f64>]) -> Option<Interval> {
    let groups: Vec<&Vec<f64>> = groups.iter().filter(|g| !g.is_empty()).collect();
    let all = groups.iter().flat_map(|g| g.iter());
    if groups.is_empty() || all.clone().any(|v| !v.is_finite()) {
        return None;
    }
    let total: usize = groups.iter().map(|g| g.len()).sum();
    let mean = all.sum::<f64>() / total as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(BOOTSTRAP_SEED);
    let mut means: Vec<f64> = (0..RESAMPLES)
        .map(|_| {
            let (mut sum, mut n) = (0.0, 0usize);
            for _ in 0..groups.len() {
                let g = groups[rng.random_range(0..groups.len())];
                for _ in 0..g.len() {
                    sum += g[rng.random_range(0..g.len())];
                }
                n += g.len();
            }
            sum / n as f64
        })
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |p: f64| means[((p * (RESAMPLES - 1) as f64).round() as usize).min(RESAMPLES - 1)];
    Some(Interval {
        mean,
        low: at(0.025),
        high: at(0.975),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interval_holds_the_mean_and_is_a_point_for_constant_data() {
        let ci = seed_sample_bootstrap(&[vec![2.0; 5], vec![2.0; 5]]).unwrap();
        assert_eq!((ci.mean, ci.low, ci.high), (2.0, 2.0, 2.0));
        let ci = seed_sample_bootstrap(&[vec![1.0, 2.0, 3.0], vec![4.0, 5.0, 6.0]]).unwrap();
        assert!((ci.mean - 3.5).abs() < 1e-12);
        assert!(ci.low < ci.mean && ci.mean < ci.high, "{ci:?}");
        assert!(ci.low >= 1.0 && ci.high <= 6.0);
    }

    #[test]
    fn disagreeing_seeds_widen_the_interval_beyond_a_pooled_one() {
        // The same 20 values, split between two seeds that disagree, or one seed.
        let low: Vec<f64> = (0..10).map(|i| i as f64 * 0.01).collect();
        let high: Vec<f64> = (0..10).map(|i| 10.0 + i as f64 * 0.01).collect();
        let split = seed_sample_bootstrap(&[low.clone(), high.clone()]).unwrap();
        let pooled = seed_sample_bootstrap(&[[low, high].concat()]).unwrap();
        assert!((split.mean - pooled.mean).abs() < 1e-12);
        assert!(
            split.high - split.low > 1.5 * (pooled.high - pooled.low),
            "{split:?} against {pooled:?}"
        );
    }

    #[test]
    fn no_samples_or_a_nan_give_no_interval() {
        assert_eq!(seed_sample_bootstrap(&[]), None);
        assert_eq!(seed_sample_bootstrap(&[vec![]]), None);
        assert_eq!(seed_sample_bootstrap(&[vec![1.0, f64::NAN]]), None);
    }
}
