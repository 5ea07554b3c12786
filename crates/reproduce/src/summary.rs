//! The types of a reproduce's results (`results.json`), which the report modules read and the
//! pipeline fills: the summary, each job's timing and failure, each method's report at one
//! training seed, the cells' intervals, a sweep's point results and a local bound's rows.

use serde::Serialize;

use crate::verdicts::ClaimOverSeeds;
use gps_eval::method::Method;
use gps_eval::report::EvalReport;
use gps_eval::stats::Interval;
use hand_sim::Task;
use lfd_core::Split;
use std::collections::BTreeMap;

/// Time spent on one job.
#[derive(Debug, Clone, Serialize)]
pub struct JobTiming {
    pub task: Task,
    pub method: Method,
    pub seed: u64,
    /// 0 for the hand-designed baselines.
    pub train_seconds: f64,
    pub eval_seconds: f64,
}

/// Where a report's jobs ran.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RanOn {
    LocalPool,
    SlurmArray,
}

/// A job that failed in this invocation.
#[derive(Debug, Clone, Serialize)]
pub struct FailedJob {
    pub job: String,
    pub error: String,
    /// Its log, relative to the output folder.
    pub log: String,
}

/// `results.json`: everything the report was made from.
#[derive(Debug, Clone, Serialize)]
pub struct ReproduceSummary {
    pub command: String,
    pub commit: String,
    /// The CPU's model name, and which libtorch kernels ran (see `gps_policy::libtorch_cpu`):
    /// the policy network's numbers depend on them.
    pub cpu: String,
    pub libtorch_kernels: String,
    pub quick: bool,
    pub samples: usize,
    pub training_iterations: Option<usize>,
    pub seeds: Vec<u64>,
    /// Jobs run at once by a local pool; the array tasks of the last submission on Slurm.
    pub workers: usize,
    pub ran_on: RanOn,
    pub wall_seconds: f64,
    pub timings: Vec<JobTiming>,
    pub claims: Vec<ClaimOverSeeds>,
    pub intervals: Vec<CellInterval>,
    pub failed_jobs: Vec<FailedJob>,
    pub reports: Vec<SeededReport>,
    /// The generalization curves of the valve and the bottle, every method's (none in a
    /// sweep).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub generalization: Vec<gps_eval::generalization::TaskCurves>,
    /// A sweep's results per grid point (none for the paper's reproduce).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub points: Vec<PointResult>,
    /// A local-bound study's rows, one per placement (none otherwise).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub local_bound: Vec<BoundRow>,
}

/// One method's evaluation at one training seed.
#[derive(Debug, Clone, Serialize)]
pub struct SeededReport {
    pub seed: u64,
    /// In a sweep, the grid point the report is of (several points share a method).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub point: Option<String>,
    #[serde(flatten)]
    pub report: EvalReport,
}

/// One cell of the across-seeds tables: a measure's mean over every seed's samples at one
/// placement, with its 95% interval (see [`seed_sample_bootstrap`]).
#[derive(Debug, Clone, Serialize)]
pub struct CellInterval {
    pub task: Task,
    pub method: Method,
    pub placement: String,
    pub measure: String,
    /// The seeds whose samples it pools.
    pub seeds: Vec<u64>,
    #[serde(flatten)]
    pub interval: Interval,
}

/// One grid point's results.
#[derive(Debug, Clone, Serialize)]
pub struct PointResult {
    pub point: String,
    pub task: String,
    pub method: String,
    /// The grid's values at this point, by dotted config key (TOML).
    pub settings: BTreeMap<String, String>,
    /// The training seeds whose jobs finished.
    pub seeds: Vec<u64>,
    /// Per measure, pooled over the evaluated placements.
    pub measures: BTreeMap<String, Interval>,
}

/// One placement's bound over the finished seeds.
#[derive(Debug, Clone, Serialize)]
pub struct BoundRow {
    pub task: Task,
    pub placement: String,
    pub split: Split,
    pub seeds: Vec<u64>,
    /// The task measure of the noise-free controller, per seed (mean over samples).
    pub controller_per_seed: Vec<f64>,
    pub controller: Option<Interval>,
    /// The task measure of the policy distilled from it, at the same placement.
    pub policy: Option<Interval>,
}
