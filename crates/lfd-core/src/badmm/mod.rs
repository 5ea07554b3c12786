//! The BADMM pieces of guided policy search beyond the cost augmentation
//! ([`crate::lqg::BadmmAugmentation`]): the dual variables and their step, the policy
//! weight update, the sample estimate of the policy-controller KL, and the Laplace
//! estimates and multiplier update of the step-size rule (docs/design.md 4.5).

pub mod duals;
pub mod policy_kl;
pub mod step_size;

pub use duals::{BadmmDuals, DualRates, PolicyWeightRule};
pub use policy_kl::sample_policy_kl;
pub use step_size::{
    laplace_cost, laplace_objective, laplace_policy_kl, ObjectiveEstimates, StepSizeRule,
};
