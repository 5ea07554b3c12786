//! The error type of every public function of hand-sim.

use thiserror::Error;

/// Why the simulator refused its input or could not finish a rollout.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    /// A task name that is not one of the scenes.
    #[error("unknown task `{name}`: expected one of {valid}")]
    UnknownTask { name: String, valid: String },
    /// A placement (condition) name or index that the scene does not have.
    #[error("unknown placement `{name}` for task {task}: expected one of {valid}")]
    UnknownPlacement {
        task: String,
        name: String,
        valid: String,
    },
    /// A generalization curve asked of a task without a placement axis (the abacus).
    #[error(
        "task {task} has no placement axis: its placements move the object between fingers, \
         not along a line (generalization curves exist for valve and bottle)"
    )]
    NoPlacementAxis { task: String },
    /// An offset of the generalization curve that cannot be placed.
    #[error("invalid placement offset {offset_m} m: {reason}")]
    InvalidOffset { offset_m: f64, reason: String },
    /// A scripted sequence name that the task does not have.
    #[error("unknown open-loop sequence `{name}` for task {task}: expected one of {valid}")]
    UnknownSequence {
        task: String,
        name: String,
        valid: String,
    },
    /// A physical parameter outside its valid range.
    #[error("invalid hand parameter `{field}` = {value}: {expected}")]
    InvalidParameter {
        field: String,
        value: f64,
        expected: String,
    },
    /// A policy produced an action of the wrong size or with a non-finite entry.
    #[error("invalid action at time step {step}: {reason}")]
    InvalidAction { step: usize, reason: String },
    /// An object configuration of the wrong size or with a non-finite entry.
    #[error("invalid object configuration for task {task}: {reason}")]
    InvalidObjectConfiguration { task: String, reason: String },
    /// The physics produced a non-finite number (a blow-up).
    #[error("simulation diverged at time step {step}: {what} is not finite")]
    Diverged { step: usize, what: String },
    /// An error from lfd-core (layout or sample construction).
    #[error(transparent)]
    Core(#[from] lfd_core::LfdError),
}
