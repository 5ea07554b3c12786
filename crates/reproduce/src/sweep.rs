//! Sweep files: studies beyond the paper's reproduce, as a grid of tasks, trained methods
//! (the preset's variants), config overrides and training seeds, each grid point trained and
//! evaluated at every seed by the same jobs, pool and Slurm array a reproduce uses
//! (`gps-cli reproduce --sweep FILE`).
//!
//! ```toml
//! tasks = ["valve"]                  # required: valve, abacus, bottle
//! methods = ["ours", "oracle"]       # trained methods of each task (default: ours)
//! seeds = [1, 2, 3]                  # required: training seeds
//! samples = 10                       # evaluation samples per placement (default 10)
//! eval_seed = 1000                   # base seed of the evaluation samples (default 1000)
//! iterations = 5                     # outer iterations per training (default: the preset's)
//! [config]                           # overrides of every point's config (any preset key)
//! policy.epochs = 20
//! [grid]                             # dotted config key = the values to try; the grid is
//! "samples.per_condition" = [3, 5]   # every combination of them
//! "policy.hidden" = [[16, 16], [64, 64]]
//! ```

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

use crate::error::ReproduceError;
use crate::plan::{GridPoint, Plan};
use gps_eval::baselines::{methods, MethodKind};
use gps_eval::method::Method;

/// A sweep file, as written (unknown keys are refused).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    tasks: Vec<hand_sim::Task>,
    #[serde(default = "default_methods")]
    methods: Vec<String>,
    seeds: Vec<u64>,
    #[serde(default = "default_samples")]
    samples: usize,
    #[serde(default = "default_eval_seed")]
    eval_seed: u64,
    iterations: Option<usize>,
    #[serde(default)]
    config: toml::Table,
    #[serde(default)]
    grid: BTreeMap<String, Vec<toml::Value>>,
}

fn default_methods() -> Vec<String> {
    vec!["ours".into()]
}
fn default_samples() -> usize {
    10
}
fn default_eval_seed() -> u64 {
    1000
}

fn error(file: &Path, message: impl Into<String>) -> ReproduceError {
    ReproduceError::Sweep {
        file: file.into(),
        message: message.into(),
    }
}

/// Reads and checks the sweep file `path` and returns its plan.
pub fn load(path: &Path) -> Result<Plan, ReproduceError> {
    let text = std::fs::read_to_string(path).map_err(ReproduceError::io(path, "cannot read"))?;
    let table = gps_run::config::parse_table(&text, &path.display().to_string())?;
    let file: SweepFile =
        serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
            ReproduceError::SweepKey {
                file: path.into(),
                key: e.path().to_string(),
                source: Box::new(e.into_inner()),
            }
        })?;
    check(path, &file)?;
    let points = grid_points(path, &file)?;
    Ok(Plan::sweep(
        points,
        &file.seeds,
        file.samples,
        file.eval_seed,
    ))
}

/// The checks that need more than the types: non-empty, distinct lists, known methods.
fn check(path: &Path, f: &SweepFile) -> Result<(), ReproduceError> {
    if f.tasks.is_empty() {
        return Err(error(
            path,
            "key `tasks`: expected at least one task (valve, abacus, bottle)",
        ));
    }
    if f.seeds.is_empty() {
        return Err(error(
            path,
            "key `seeds`: expected at least one training seed",
        ));
    }
    if f.samples == 0 {
        return Err(error(path, "key `samples`: expected at least 1"));
    }
    if f.iterations == Some(0) {
        return Err(error(path, "key `iterations`: expected at least 1"));
    }
    for (key, list) in [
        (
            "tasks",
            f.tasks
                .iter()
                .map(|t| t.name().to_string())
                .collect::<Vec<_>>(),
        ),
        ("methods", f.methods.clone()),
        ("seeds", f.seeds.iter().map(u64::to_string).collect()),
    ] {
        if let Some(dup) = list
            .iter()
            .enumerate()
            .find_map(|(i, x)| list[..i].contains(x).then_some(x))
        {
            return Err(error(
                path,
                format!("key `{key}`: `{dup}` is given twice (expected distinct values)"),
            ));
        }
    }
    for (key, values) in &f.grid {
        if values.is_empty() {
            return Err(error(
                path,
                format!("key `grid.\"{key}\"`: expected at least one value"),
            ));
        }
    }
    for &task in &f.tasks {
        for m in &f.methods {
            let spec = Method::from_name(m)
                .ok()
                .and_then(|m| methods(task).into_iter().find(|x| x.method == m));
            match spec {
                Some(x) if matches!(x.kind, MethodKind::Trained { .. }) => {}
                _ => {
                    let trained: Vec<String> = methods(task)
                        .into_iter()
                        .filter(|x| matches!(x.kind, MethodKind::Trained { .. }))
                        .map(|x| x.method.name())
                        .collect();
                    return Err(error(
                        path,
                        format!(
                        "key `methods`: task `{}` has no trained method `{m}` (expected one of {})",
                        task.name(),
                        trained.join(", ")
                    ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Every combination of the grid's values, in key order with the last key varying fastest.
fn combinations(grid: &BTreeMap<String, Vec<toml::Value>>) -> Vec<Vec<(String, toml::Value)>> {
    let mut combos: Vec<Vec<(String, toml::Value)>> = vec![Vec::new()];
    for (key, values) in grid {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                values.iter().map(move |v| {
                    let mut c = c.clone();
                    c.push((key.clone(), v.clone()));
                    c
                })
            })
            .collect();
    }
    combos
}

/// Sets the dotted `key` (`policy.hidden`) of `table` to `value`.
fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().unwrap_or(key);
    let mut t = table;
    for part in parts {
        let entry = t
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if !entry.is_table() {
            *entry = toml::Value::Table(toml::Table::new());
        }
        t = entry.as_table_mut().expect("a table, just made one");
    }
    t.insert(last.to_string(), value);
}

/// The grid points of every task and method, each with its config overlay, checked against
/// the task's preset so that a misspelt or mistyped key is refused before anything runs.
fn grid_points(path: &Path, f: &SweepFile) -> Result<Vec<GridPoint>, ReproduceError> {
    let mut points = Vec::new();
    let combos = combinations(&f.grid);
    for &task in &f.tasks {
        for m in &f.methods {
            let method = methods(task)
                .into_iter()
                .find(|x| Method::from_name(m) == Ok(x.method))
                .expect("checked");
            let MethodKind::Trained { variant } = method.kind else {
                unreachable!("checked: trained methods only")
            };
            for (i, combo) in combos.iter().enumerate() {
                let mut table = gps_run::config::parse_table(variant.unwrap_or(""), m)?;
                gps_run::config::merge(&mut table, f.config.clone());
                if let Some(n) = f.iterations {
                    table.insert("iterations".into(), toml::Value::Integer(n as i64));
                }
                for (key, value) in combo {
                    set_dotted(&mut table, key, value.clone());
                }
                let config = toml::to_string(&table).map_err(|source| ReproduceError::Overlay {
                    file: path.display().to_string(),
                    source,
                })?;
                let name = format!("{}_{m}_g{i}", task.name());
                validate(path, task, &name, &config)?;
                points.push(GridPoint {
                    name,
                    task,
                    method: method.method,
                    settings: combo
                        .iter()
                        .map(|(k, v)| (k.clone(), v.to_string()))
                        .collect(),
                    config,
                    bound_at: None,
                });
            }
        }
    }
    Ok(points)
}

/// Loads `config` over `task`'s preset as `train` would, naming the sweep file and the point
/// in the error.
fn validate(
    path: &Path,
    task: hand_sim::Task,
    point: &str,
    config: &str,
) -> Result<(), ReproduceError> {
    let dir = tempfile_dir()?;
    let file = dir.join(format!("{point}.toml"));
    std::fs::write(&file, config).map_err(|e| ReproduceError::file(&file, e))?;
    let result = gps_run::config::TrainConfig::load(task, Some(&file));
    let _ = std::fs::remove_dir_all(&dir);
    result
        .map(|_| ())
        .map_err(|source| ReproduceError::GridPoint {
            file: path.into(),
            point: point.into(),
            source: Box::new(source),
        })
}

/// A fresh private folder under the system's temporary folder: named by the process, the
/// second and a per-process count, since calls within one second (parallel tests, grid
/// points) would otherwise share a folder and read each other's point files.
fn tempfile_dir() -> Result<std::path::PathBuf, ReproduceError> {
    static CALLS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let call = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!(
        "gps-cli-sweep-{}-{}-{call}",
        std::process::id(),
        crate::slurm::unix_now()
    ));
    std::fs::create_dir_all(&dir).map_err(ReproduceError::io(&dir, "cannot create"))?;
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load_text(text: &str) -> Result<Plan, ReproduceError> {
        let dir =
            std::env::temp_dir().join(format!("sweep-test-{}-{}", std::process::id(), text.len()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("sweep.toml");
        std::fs::write(&path, text).unwrap();
        let plan = load(&path);
        let _ = std::fs::remove_dir_all(&dir);
        plan
    }

    #[test]
    fn the_grid_is_every_combination_at_every_seed() {
        let plan = load_text(
            "tasks = [\"valve\"]\nmethods = [\"ours\", \"oracle\"]\nseeds = [1, 2]\niterations = 1\n[grid]\n\"samples.per_condition\" = [2, 3]\n\"policy.epochs\" = [5, 10, 20]\n",
        )
        .unwrap();
        assert_eq!(plan.points.len(), 2 * 6);
        assert_eq!(plan.jobs.len(), 2 * 6 * 2);
        let p = &plan.points[7];
        assert_eq!(p.name, "valve_oracle_g1");
        assert_eq!(p.settings["policy.epochs"], "5");
        assert_eq!(p.settings["samples.per_condition"], "3");
        let table: toml::Table = p.config.parse().unwrap();
        assert_eq!(table["iterations"].as_integer(), Some(1));
        assert_eq!(table["samples"]["per_condition"].as_integer(), Some(3));
        assert_eq!(plan.jobs[0].name(), "valve_ours_g0_seed1");
        assert_eq!(plan.report_order().len(), plan.jobs.len());
    }

    #[test]
    fn bad_sweeps_name_the_key_and_what_was_expected() {
        let cases = [
            ("tasks = [\"valve\"]\nseeds = [1]\ncolour = 3\n", "colour"),
            ("tasks = [\"kettle\"]\nseeds = [1]\n", "tasks"),
            ("tasks = [\"valve\"]\nseeds = []\n", "seeds"),
            ("tasks = [\"valve\"]\nseeds = [1, 1]\n", "twice"),
            (
                "tasks = [\"bottle\"]\nmethods = [\"oracle\"]\nseeds = [1]\n",
                "no trained method `oracle`",
            ),
            (
                "tasks = [\"valve\"]\nseeds = [1]\n[grid]\n\"policy.epochs\" = []\n",
                "at least one value",
            ),
            (
                "tasks = [\"valve\"]\nseeds = [1]\n[grid]\n\"policy.epochz\" = [3]\n",
                "epochz",
            ),
            (
                "tasks = [\"valve\"]\nseeds = [1]\n[grid]\n\"policy.epochs\" = [\"many\"]\n",
                "valve_ours_g0",
            ),
            ("tasks = [\"valve\"\n", "sweep.toml"),
        ];
        for (text, needle) in cases {
            let message = load_text(text).expect_err(text).to_string();
            assert!(message.contains("sweep.toml"), "{text}: {message}");
            assert!(
                message.contains(needle),
                "{text}: `{needle}` not in {message}"
            );
        }
    }
}
