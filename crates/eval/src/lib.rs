//! gps-eval: evaluating trained runs and the paper's hand-designed baselines on the simulated
//! hand, and checking the paper's claims on the reports, as a library (what `gps-cli eval`
//! runs and what every reproduce job evaluates with).
//!
//! - [`eval`]: a run's `policy.json` (or any `lfd_core::Policy`) rolled out from a task's
//!   placements, with per-sample seeds, into a [`report::EvalReport`] (`report.json`,
//!   `report.md`, and with traces [`trace_html`]'s 3-D pages);
//! - [`baselines`]: the methods of the paper's tables (trained variants, overlays in
//!   `presets/variants/`, and the open-loop hand-designed sequences), and [`method`], their
//!   names;
//! - [`generalization`]: the generalization curve along a task's placement axis (SVG);
//! - [`claims`]: the paper's claims checked on the reports; [`stats`]: their intervals.
//!
//! Every fallible function returns [`EvalError`]. The crate sits on gps-run (a run's saved
//! config and policy, atomic writes, the figures' shared drawing), gps-policy and hand-sim;
//! gps-cli builds on it.

pub mod baselines;
pub mod claims;
pub mod error;
pub mod eval;
pub mod generalization;
pub mod method;
pub mod report;
pub mod stats;
pub mod trace_html;

pub use error::EvalError;
