//! Guided policy search with demonstration selection: the outer iteration of Gupta, Eppner,
//! Levine and Abbeel (IROS 2016), Algorithm 1, as a library generic over the environment
//! ([`lfd_core::Environment`]) and over the global policy's learner ([`PolicyLearner`]).
//!
//! One module per step of the algorithm, in the order [`run_iteration`] calls them:
//! [`sampling`], [`dynamics`], [`demo_selection`], then BADMM's [`policy_step`],
//! [`dual_step`], [`step_size`] and [`trajectory_step`]. The numerics of each step live in
//! lfd-core; this crate decides which data each step sees, in which order, with which seed.
//! Everything a run carries between iterations is [`ConditionState`] (one per training
//! condition) and the learner; everything fixed is a [`Problem`].

pub mod condition;
pub mod demo_selection;
pub mod dual_step;
pub mod dynamics;
pub mod error;
pub mod iteration;
pub mod learner;
pub mod outcome;
pub mod policy_step;
pub mod problem;
pub mod sampling;
pub mod seeds;
pub mod settings;
pub mod step_size;
#[cfg(test)]
mod test_support;
pub mod trajectory_step;

pub use condition::{ConditionState, PreviousIteration};
pub use error::GpsError;
pub use iteration::{run_iteration, Phase};
pub use learner::{
    EarlyStopping, FitSettings, GlobalPolicy, MeanPolicy, NoisyPolicy, PolicyLearner,
    RegressionBatch,
};
pub use outcome::{
    rejection_of, within_trust_region, ConditionOutcome, IterationOutcome, Timings, UpdateRejection,
};
pub use problem::{IterationError, Problem};
pub use settings::{
    Algorithm, BadmmSettings, DemoSelection, GpsSettings, MdgpsSettings, PolicyFitSettings,
    SampleSettings, StepRule, TrajectorySettings,
};
