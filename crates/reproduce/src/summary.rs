//! The types of a reproduce's results (`results.json`), which the report modules read and the
//! pipeline fills: the summary, each job's timing and failure, each method's report at one
//! training seed, the cells' intervals, a sweep's point results and a local bound's rows.

use serde::Serialize;
use std::path::Path;

use crate::error::ReproduceError;
use crate::verdicts::ClaimOverSeeds;
use gps_eval::method::Method;
use gps_eval::report::EvalReport;
use gps_eval::stats::Interval;
use hand_sim::{Measure, Task};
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

impl ReproduceSummary {
    /// The line a reproduce into `out` ends with: what it did in how long and where its report
    /// is (`report.md`, `sweep.md` or `local_bound.md`); or, when jobs failed, the error
    /// naming them, their logs and how to retry them.
    pub fn closing_line(&self, out: &Path) -> Result<String, ReproduceError> {
        let report = out.join(if !self.local_bound.is_empty() {
            "local_bound.md"
        } else if self.points.is_empty() {
            "report.md"
        } else {
            "sweep.md"
        });
        if !self.failed_jobs.is_empty() {
            let names: Vec<&str> = self.failed_jobs.iter().map(|f| f.job.as_str()).collect();
            let logs: Vec<&str> = self.failed_jobs.iter().map(|f| f.log.as_str()).collect();
            return Err(ReproduceError::JobsFailed(format!(
                "{} of {} jobs failed ({}; logs {}); the report at {} marks their cells and names the errors; run the same command again (or, on Slurm, `reproduce --resubmit-failed --out {}`) to retry them",
                names.len(),
                self.reports.len() + names.len(),
                names.join(", "),
                logs.join(", "),
                report.display(),
                out.display()
            )));
        }
        if !self.local_bound.is_empty() {
            return Ok(format!(
                "bounded {} placements at {} seeds in {:.1} min; table at {}\n",
                self.local_bound.len(),
                self.seeds.len(),
                self.wall_seconds / 60.0,
                report.display()
            ));
        }
        if !self.points.is_empty() {
            return Ok(format!(
                "swept {} grid points at {} seeds in {:.1} min; table at {}\n",
                self.points.len(),
                self.seeds.len(),
                self.wall_seconds / 60.0,
                out.join("sweep.md").display()
            ));
        }
        let robust = self.claims.iter().filter(|c| c.holds).count();
        Ok(format!(
            "reproduced in {:.1} min: {robust} of {} claims hold at every seed; report at {}\n",
            self.wall_seconds / 60.0,
            self.claims.len(),
            report.display()
        ))
    }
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
    pub measure: Measure,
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
    pub measures: BTreeMap<Measure, Interval>,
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
