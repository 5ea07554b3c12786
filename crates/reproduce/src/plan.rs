//! The job table of a reproduce: one job per (task, method, training seed), each independent
//! of the others, with everything a worker process needs to run one of them. Saved as
//! `OUT/plan.json`, so that `gps-cli reproduce --job K --out OUT` can run job K alone (a pool
//! worker here, an array task on a cluster) and a restarted reproduce can tell whether the
//! folder holds the same experiment.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::ReproduceError;
use gps_eval::baselines::{methods, MethodKind, MethodSpec};
use gps_eval::eval::PlacementSet;
use gps_eval::method::Method;
use gps_run::atomic::write_atomic;

/// Bumped when the plan's meaning changes, so an old folder is not resumed as if it were new.
pub const PLAN_FORMAT_VERSION: u32 = 1;

/// The tasks in the paper's order.
pub const TASKS: [hand_sim::Task; 3] = [
    hand_sim::Task::Valve,
    hand_sim::Task::Abacus,
    hand_sim::Task::Bottle,
];

/// One training and evaluation (or, for a hand-designed baseline, one evaluation).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Job {
    pub task: hand_sim::Task,
    /// The report's method (`ours`, `single_demo_1`, `hand_designed`, ...).
    pub method: Method,
    /// The training seed; a hand-designed baseline has no training, so its seed only names it.
    pub seed: u64,
    /// In a sweep, the grid point's name: the job trains with `configs/<point>.toml`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point: Option<String>,
}

impl Job {
    /// `<task>_<method>_seed<S>` (in a sweep `<point>_seed<S>`): the job's run folder, eval
    /// report and result file name.
    pub fn name(&self) -> String {
        match &self.point {
            Some(point) => format!("{point}_seed{}", self.seed),
            None => format!("{}_{}_seed{}", self.task.name(), self.method, self.seed),
        }
    }

    /// The method of the task's experiment this job runs.
    pub fn method(&self) -> Result<MethodSpec, ReproduceError> {
        methods(self.task)
            .into_iter()
            .find(|m| m.method == self.method)
            .ok_or_else(|| {
                ReproduceError::Usage(format!(
                    "job {}: task `{}` has no method `{}`",
                    self.name(),
                    self.task.name(),
                    self.method
                ))
            })
    }
}

/// Everything a reproduce computes, apart from timings, is a function of its plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub format_version: u32,
    /// Evaluation samples per placement.
    pub samples: usize,
    /// Base seed of the evaluation samples (shared by every method and training seed, so
    /// methods are compared on the same sensor noise and placement jitter).
    pub eval_seed: u64,
    /// Training iterations per run in quick mode; `None` runs each preset's own count.
    pub quick_iterations: Option<usize>,
    /// The tasks, in the paper's order (a plan saved before `--tasks` existed has them all).
    #[serde(default = "every_task")]
    pub tasks: Vec<hand_sim::Task>,
    /// The training seeds, in the order given.
    pub seeds: Vec<u64>,
    /// The jobs in the order the pool starts them (see [`Plan::new`]).
    pub jobs: Vec<Job>,
    /// A sweep's grid points (see [`crate::sweep`]); empty for the paper's reproduce.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub points: Vec<GridPoint>,
}

/// One grid point: a task, a trained method and one value of every grid key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridPoint {
    /// `<task>_<method>_g<i>`, i the index of the grid combination.
    pub name: String,
    pub task: hand_sim::Task,
    pub method: Method,
    /// The grid's value at this point, by dotted key, as TOML.
    pub settings: BTreeMap<String, String>,
    /// The point's whole config overlay (variant, `[config]`, iterations and settings).
    pub config: String,
    /// In a local-bound study ([`crate::local_bound`]), the one placement the point trains a
    /// controller at and evaluates it at; `None` in a sweep.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bound_at: Option<String>,
}

fn every_task() -> Vec<hand_sim::Task> {
    TASKS.to_vec()
}

/// Which placements the jobs of `plan` are evaluated from. The paper's reproduce, the final
/// report: all of them (training, validation and test), so that the report shows every
/// method at the training placements (the paper's likely protocol: its valve positions may be
/// where its controllers were trained) and at the validation placements beside the held-out
/// test placements the claims use. A sweep, which exists to choose settings: the training and
/// validation placements only, so that no choice is made on the test placements. A
/// placement's evaluation seeds depend on its index only, so its samples are the same
/// whichever set it is evaluated in.
pub fn evaluation_placements(plan: &Plan) -> PlacementSet {
    if plan.points.is_empty() {
        PlacementSet::ALL
    } else {
        PlacementSet::SELECTION
    }
}

/// A rough relative cost of a job, used only to start the longest jobs first (which shortens
/// the pool's wall time): the bottle trains longest, then the valve, then the abacus; the
/// hand-designed baselines only evaluate.
fn cost_rank(task: hand_sim::Task, method: &MethodSpec) -> u32 {
    match (method.kind, task) {
        (MethodKind::HandDesigned { .. }, _) => 0,
        (MethodKind::Trained { .. }, hand_sim::Task::Bottle) => 3,
        (MethodKind::Trained { .. }, hand_sim::Task::Valve) => 2,
        (MethodKind::Trained { .. }, hand_sim::Task::Abacus) => 1,
    }
}

impl Plan {
    /// The jobs of every task of `tasks` (in the paper's order), method and seed: longest
    /// first, and within one cost class in the paper's task and method order, seed by seed.
    pub fn new(
        tasks: &[hand_sim::Task],
        seeds: &[u64],
        samples: usize,
        eval_seed: u64,
        quick_iterations: Option<usize>,
    ) -> Plan {
        let mut ranked: Vec<(u32, Job)> = Vec::new();
        let tasks: Vec<hand_sim::Task> = TASKS.into_iter().filter(|t| tasks.contains(t)).collect();
        for &task in &tasks {
            for method in methods(task) {
                for &seed in seeds {
                    let job = Job {
                        task,
                        method: method.method,
                        seed,
                        point: None,
                    };
                    ranked.push((cost_rank(task, &method), job));
                }
            }
        }
        // A stable sort keeps the paper's order within a cost class.
        ranked.sort_by_key(|(rank, _)| std::cmp::Reverse(*rank));
        Plan {
            format_version: PLAN_FORMAT_VERSION,
            samples,
            eval_seed,
            quick_iterations,
            tasks,
            seeds: seeds.to_vec(),
            jobs: ranked.into_iter().map(|(_, job)| job).collect(),
            points: Vec::new(),
        }
    }

    /// A sweep's plan: one job per grid point and seed, the longest tasks first, then point
    /// by point and seed by seed. Each job trains with its point's config (written as
    /// `configs/<point>.toml`), which carries any iteration count of its own.
    pub fn sweep(points: Vec<GridPoint>, seeds: &[u64], samples: usize, eval_seed: u64) -> Plan {
        let mut ranked: Vec<(u32, Job)> = Vec::new();
        for point in &points {
            let rank = methods(point.task)
                .iter()
                .find(|m| m.method == point.method)
                .map_or(0, |m| cost_rank(point.task, m));
            for &seed in seeds {
                let job = Job {
                    task: point.task,
                    method: point.method,
                    seed,
                    point: Some(point.name.clone()),
                };
                ranked.push((rank, job));
            }
        }
        ranked.sort_by_key(|(rank, _)| std::cmp::Reverse(*rank));
        let tasks = TASKS
            .into_iter()
            .filter(|t| points.iter().any(|p| p.task == *t))
            .collect();
        Plan {
            format_version: PLAN_FORMAT_VERSION,
            samples,
            eval_seed,
            quick_iterations: None,
            tasks,
            seeds: seeds.to_vec(),
            jobs: ranked.into_iter().map(|(_, job)| job).collect(),
            points,
        }
    }

    /// The jobs in report order: the paper's task and method order, then seed order.
    /// In a sweep: grid point by grid point, then seed order.
    pub fn report_order(&self) -> Vec<&Job> {
        let mut order: Vec<&Job> = Vec::new();
        for point in &self.points {
            for seed in &self.seeds {
                order.extend(
                    self.jobs
                        .iter()
                        .find(|j| j.point.as_deref() == Some(&point.name) && j.seed == *seed),
                );
            }
        }
        if !self.points.is_empty() {
            return order;
        }
        for &task in &self.tasks {
            for method in methods(task) {
                for seed in &self.seeds {
                    if let Some(job) = self
                        .jobs
                        .iter()
                        .find(|j| j.task == task && j.method == method.method && j.seed == *seed)
                    {
                        order.push(job);
                    }
                }
            }
        }
        order
    }
}

/// The folders and files of a reproduce's output folder.
#[derive(Debug, Clone)]
pub struct Layout {
    pub out: PathBuf,
}

impl Layout {
    pub fn plan(&self) -> PathBuf {
        self.out.join("plan.json")
    }
    /// The trained baselines' variant configs, written before any job starts.
    pub fn config(&self, task: hand_sim::Task, method: Method) -> PathBuf {
        self.out
            .join("configs")
            .join(format!("{}_{method}.toml", task.name()))
    }
    /// A sweep's grid point's config, written before any job starts.
    pub fn point_config(&self, point: &str) -> PathBuf {
        self.out.join("configs").join(format!("{point}.toml"))
    }
    /// The config overlay job `job` trains with, if any.
    pub fn job_config(&self, job: &Job, variant: Option<&str>, quick: bool) -> Option<PathBuf> {
        match &job.point {
            Some(point) => Some(self.point_config(point)),
            None => (variant.is_some() || quick).then(|| self.config(job.task, job.method)),
        }
    }
    pub fn run(&self, job: &Job) -> PathBuf {
        self.out.join("runs").join(job.name())
    }
    pub fn eval(&self, job: &Job) -> PathBuf {
        self.out.join("eval").join(format!("{}.json", job.name()))
    }
    /// A finished job's outcome; its presence is what marks the job done.
    pub fn result(&self, job: &Job) -> PathBuf {
        self.out.join("jobs").join(format!("{}.json", job.name()))
    }
    /// A job's stdout and stderr.
    pub fn log(&self, job: &Job) -> PathBuf {
        self.out.join("logs").join(format!("{}.log", job.name()))
    }
    /// Every folder reproduce creates.
    pub fn folders(&self) -> [PathBuf; 5] {
        ["configs", "runs", "eval", "jobs", "logs"].map(|d| self.out.join(d))
    }
}

/// The copy of the sweep file a sweep's output folder keeps (what its jobs were planned from).
pub(crate) const SWEEP_COPY: &str = "sweep.toml";

/// `value` (`what`, for the error) as pretty JSON, as reproduce writes its files.
pub(crate) fn to_json<T: Serialize>(
    value: &T,
    what: &'static str,
) -> Result<Vec<u8>, ReproduceError> {
    Ok(serde_json::to_vec_pretty(value).map_err(gps_run::RunError::json(what))?)
}

/// Reads the plan a reproduce saved in `path`.
pub fn load(path: &Path) -> Result<Plan, ReproduceError> {
    let text = std::fs::read_to_string(path).map_err(|e| ReproduceError::file(path, e))?;
    serde_json::from_str(&text).map_err(ReproduceError::corrupt(path, "a reproduce plan"))
}

/// Saves `plan` to `path` atomically.
pub fn save(path: &Path, plan: &Plan) -> Result<(), ReproduceError> {
    Ok(write_atomic(path, &to_json(plan, "the reproduce plan")?)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_task_method_and_seed_is_one_job_longest_first() {
        let plan = Plan::new(&TASKS, &[1, 2, 3], 10, 1000, None);
        let per_seed: usize = TASKS.iter().map(|&t| methods(t).len()).sum();
        assert_eq!(plan.jobs.len(), 3 * per_seed);
        let names: std::collections::BTreeSet<String> = plan.jobs.iter().map(Job::name).collect();
        assert_eq!(names.len(), plan.jobs.len(), "job names are unique");
        assert_eq!(plan.jobs[0].name(), "bottle_ours_seed1");
        assert!(matches!(
            plan.jobs.last().unwrap().method,
            Method::HandDesigned | Method::HandDesignedN(_)
        ));
        let order: Vec<String> = plan.report_order().iter().map(|j| j.name()).collect();
        assert_eq!(
            order[..3],
            ["valve_ours_seed1", "valve_ours_seed2", "valve_ours_seed3"]
        );
        assert_eq!(order.len(), plan.jobs.len());
    }

    #[test]
    fn a_task_subset_plans_only_its_jobs() {
        let plan = Plan::new(
            &[hand_sim::Task::Bottle, hand_sim::Task::Valve],
            &[1],
            10,
            1000,
            None,
        );
        assert_eq!(plan.tasks, [hand_sim::Task::Valve, hand_sim::Task::Bottle]);
        let per_seed = methods(hand_sim::Task::Valve).len() + methods(hand_sim::Task::Bottle).len();
        assert_eq!(plan.jobs.len(), per_seed);
        assert!(plan.jobs.iter().all(|j| j.task != hand_sim::Task::Abacus));
        assert_eq!(plan.report_order().len(), plan.jobs.len());
    }

    #[test]
    fn a_plan_saved_before_tasks_existed_has_every_task() {
        let mut json = serde_json::to_value(Plan::new(&TASKS, &[1], 10, 1000, None)).unwrap();
        json.as_object_mut().unwrap().remove("tasks");
        let plan: Plan = serde_json::from_value(json).unwrap();
        assert_eq!(plan.tasks, TASKS);
    }
}
