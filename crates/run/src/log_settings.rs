//! `[log]`: what `run.mcap` keeps of each iteration. The metrics, correspondence weights and
//! log line are written at every iteration; the rollout topics (`/samples/<c>`, every
//! sample's every step, and `/scene/<c>`, one sample's 3D scene) are nearly all of the file
//! (about 0.66 MB per iteration for the bottle's four conditions of 16 samples), so a long run
//! may keep them at every `rollouts_every`-th iteration only, and always at its last one.
//! The table's absence means every iteration (and is not written, so run folders read as
//! before the key existed).

use serde::{Deserialize, Serialize};
use std::num::NonZeroUsize;

/// The `[log]` table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogSettings {
    /// Keep the rollout topics of iterations k with k mod `rollouts_every` = 0, and of the
    /// run's last iteration. 1 (the default) keeps every iteration's; 0 is refused by the
    /// TOML reader (a non-zero integer is expected).
    pub rollouts_every: NonZeroUsize,
}

impl Default for LogSettings {
    fn default() -> Self {
        LogSettings {
            rollouts_every: NonZeroUsize::MIN,
        }
    }
}

impl LogSettings {
    /// Whether this is the default (every iteration), whose table is then not written.
    pub fn is_default(&self) -> bool {
        *self == LogSettings::default()
    }

    /// Whether iteration `k` (0-based) of a run of `iterations` keeps its rollout topics.
    /// Iteration 0 always does, and so does the last, so that the first and the final
    /// controllers' samples can be viewed in every run.
    pub fn keeps_rollouts(&self, k: usize, iterations: usize) -> bool {
        k.is_multiple_of(self.rollouts_every.get()) || k + 1 == iterations
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn every(n: usize) -> LogSettings {
        LogSettings {
            rollouts_every: NonZeroUsize::new(n).unwrap(),
        }
    }

    #[test]
    fn the_default_keeps_every_iteration() {
        assert!((0..40).all(|k| LogSettings::default().keeps_rollouts(k, 40)));
        assert!(LogSettings::default().is_default());
        assert!(!every(5).is_default());
    }

    #[test]
    fn every_fifth_keeps_the_multiples_and_the_last() {
        let kept: Vec<usize> = (0..40)
            .filter(|&k| every(5).keeps_rollouts(k, 40))
            .collect();
        assert_eq!(kept, [0, 5, 10, 15, 20, 25, 30, 35, 39]);
        let kept: Vec<usize> = (0..3).filter(|&k| every(5).keeps_rollouts(k, 3)).collect();
        assert_eq!(kept, [0, 2]);
    }

    #[test]
    fn zero_is_refused_naming_the_key() {
        #[derive(Debug, Deserialize)]
        #[allow(dead_code)]
        struct Doc {
            log: LogSettings,
        }
        let err = toml::from_str::<Doc>("[log]\nrollouts_every = 0\n").unwrap_err();
        let text = err.to_string();
        assert!(text.contains("rollouts_every"), "{text}");
        assert!(text.contains("nonzero"), "{text}");
        assert!(toml::from_str::<Doc>("[log]\nevery = 2\n").is_err());
    }
}
