//! gps-run: one training run of guided policy search on the simulated hand, as a library.
//!
//! - [`config`]: the typed training configuration, a task preset (compiled in from
//!   `presets/`) with any field overridden by the user's TOML, validated with errors that
//!   name the key; with [`algorithm`], [`demo_selection`] and [`conditions`] for its tables,
//!   and [`saved_config`], the one upgrade of the configs run folders saved.
//! - [`train`]: the training session: a [`train::TrainRequest`] (what `gps-cli train` and a
//!   reproduce job ask for) starts or resumes a run folder, runs the outer iterations of
//!   `gps::run_iteration`, and after each writes the log, the checkpoint ([`train::state`])
//!   and `policy.json`.
//! - [`runlog`]: the run log `run.mcap` (JSON messages with the JSON Schemas of `schemas/`);
//!   [`iteration_log`]: the types of its per-iteration messages, which training writes and
//!   the figures read.
//! - [`run_plots`] and [`plots`]: the run's figures and the report figures' shared drawing.
//! - [`demos`], [`run_lock`], [`atomic`]: loading demonstrations, the run folder's lock and
//!   atomic writes.
//!
//! Every fallible function returns [`RunError`]. The crate sits on lfd-core, gps, gps-policy
//! and hand-sim; gps-eval, gps-reproduce and gps-cli build on it.

pub mod algorithm;
pub mod atomic;
pub mod conditions;
pub mod config;
pub mod demo_selection;
pub mod demos;
pub mod error;
pub mod iteration_log;
pub mod log_settings;
pub mod plots;
pub mod run_lock;
pub mod run_plots;
pub mod runlog;
pub mod saved_config;
pub mod train;

pub use error::RunError;
pub use train::{TrainRequest, TrainSummary};
