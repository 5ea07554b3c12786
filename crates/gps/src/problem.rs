//! Everything fixed during a run: the environment, the demonstrations' targets, the settings.

use lfd_core::demo_targets::DemoTargets;
use lfd_core::Environment;

use crate::error::GpsError;
use crate::learner::PolicyLearner;
use crate::settings::GpsSettings;

/// The fixed inputs of every outer iteration.
pub struct Problem<'a, E> {
    pub environment: &'a E,
    /// The demonstrations' object-centric Gaussians N(μ_dt, Σ_d).
    pub targets: &'a DemoTargets,
    pub settings: &'a GpsSettings,
}

/// The error type of an iteration on environment `E` with learner `L`.
pub type IterationError<E, L> = GpsError<<E as Environment>::Error, <L as PolicyLearner>::Error>;
