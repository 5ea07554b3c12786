//! The KL-constrained LQG of guided policy search: forward pass (state-action marginals),
//! cost augmentation, backward pass with the η increase on a non-positive-definite Q_uu,
//! the trajectory KL, and the dual gradient descent on η (docs/design.md 4.4).

pub mod augment;
pub mod backward;
mod dense;
pub mod dual;
pub mod forward;
pub mod kl;

pub use augment::{BadmmAugmentation, CostAugmentation, TrajOptAugmentation};
pub use backward::{backward_pass, backward_pass_traced, BackwardResult, BackwardTrace, ETA_LIMIT};
pub use dual::{dual_gradient_descent, DualIteration, DualResult, DualSettings};
pub use forward::{forward_pass, StateActionMarginals};
pub use kl::{trajectory_kl, TrajectoryKl};
