//! lfd-core: the numerics of learning dexterous manipulation from object-centric
//! demonstrations (Gupta, Eppner, Levine, Abbeel, IROS 2016), and the types every crate of
//! the workspace shares.
//!
//! Conventions (the same as the public GPS code, docs/design.md 2):
//! f64 everywhere; time-major arrays stored flat in row-major order (`a[t][i][j]` is
//! `a[(t * rows + i) * cols + j]`); state-action vectors are `y = [x; u]`.

pub mod badmm;
pub mod controller;
pub mod correspondence;
pub mod demo;
pub mod demo_targets;
pub mod dynamics_fit;
pub mod dynamics_model;
pub mod environment;
pub mod error;
pub mod exploration_noise;
pub mod gaussian;
pub mod gmm;
pub mod joint_gaussian_fit;
mod kernels;
pub mod layout;
pub mod lfd_cost;
pub mod linalg;
pub mod lqg;
pub mod mdgps;
pub mod policy_linearisation;
pub mod quadratic_cost;
pub mod sample;
pub mod trajectory_batch;

pub use controller::{LinearGaussianController, NoiseFreeController};
pub use demo::{Demo, Provenance};
pub use dynamics_model::LinearDynamics;
pub use environment::{ConditionInfo, Environment, Policy, Split};
pub use error::{LfdError, Result};
pub use layout::{BlockKind, StateBlock, StateLayout};
pub use quadratic_cost::QuadraticCost;
pub use sample::Sample;
