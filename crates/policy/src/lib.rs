//! The neural-network policy of guided policy search, π_θ(u|x) = N(μ_θ(x), diag σ²): a ReLU
//! MLP trained by BADMM's (or MDGPS's) precision-weighted regression, and its
//! [`PolicySnapshot`], the saved form (`policy.json`).
//!
//! The network sees the normalised state z = (x - x_mean) / x_std and outputs the normalised
//! action; μ_θ(x) = u_offset + u_scale ⊙ MLP(z). Both normalisations are fitted once, on the
//! first policy update's data, and are part of the saved policy. Rollouts and evaluation run the
//! snapshot's plain-Rust forward pass (no libtorch, thread-safe, deterministic); training runs
//! with the network's [`Trainer`]: libtorch on the CPU or on CUDA, or the same arithmetic in
//! plain Rust ([`native_mlp`]).
//!
//! The modules, each using only those above it:
//! - `error`: [`PolicyError`];
//! - `device`: [`Device`], where the libtorch trainer runs (`policy.device`);
//! - `snapshot`: [`PolicySnapshot`] and its layers, the observation ([`HandRelative`]),
//!   [`MeanPolicy`]; gps's `GlobalPolicy`;
//! - `epochs`: the update's rows ([`epochs::RegressionRows`]) and the epoch loop with early
//!   stopping, over what a trainer provides ([`epochs::OptimiserSteps`]);
//! - `native_mlp`: `Trainer::Native`, forward pass, gradient and Adam in plain Rust;
//! - `libtorch` (feature `libtorch`): `Trainer::Libtorch`, the libtorch MLP and its steps;
//! - `network`: [`PolicyNetwork`], gps's `PolicyLearner`.
//!
//! With the `libtorch` feature (on by default) the crate also has `libtorch_cpu`, libtorch's
//! CPU kernels pinned to one instruction set. Without it, `Trainer::Libtorch` and
//! [`Device::Cuda`] are refused with a [`PolicyError::Invalid`].

pub mod device;
pub mod epochs;
pub mod error;
#[cfg(feature = "libtorch")]
mod libtorch;
#[cfg(feature = "libtorch")]
pub mod libtorch_cpu;
pub mod native_mlp;
pub mod network;
pub mod snapshot;

pub use device::{Device, UnknownDevice};
pub use error::PolicyError;
pub use network::{PolicyNetwork, Trainer};
pub use snapshot::{DenseLayer, HandRelative, MeanPolicy, PolicySnapshot, POLICY_FORMAT_VERSION};
