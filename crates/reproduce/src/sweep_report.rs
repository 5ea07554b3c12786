//! The results of a sweep per grid point: each measure's mean over every finished seed's
//! samples at every evaluated placement, with its 95% seed-then-sample bootstrap interval
//! (`results.json`'s `points`, and `sweep.md`).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::plan::Plan;
use crate::summary::{PointResult, ReproduceSummary, SeededReport};
use gps_eval::stats::seed_sample_bootstrap;
use hand_sim::Measure;

/// The results of every grid point of `plan` from the finished jobs' reports.
pub fn point_results(plan: &Plan, reports: &[SeededReport]) -> Vec<PointResult> {
    plan.points
        .iter()
        .map(|point| {
            let mine: Vec<&SeededReport> = reports
                .iter()
                .filter(|r| r.point.as_deref() == Some(point.name.as_str()))
                .collect();
            let mut by_measure: BTreeMap<Measure, Vec<Vec<f64>>> = BTreeMap::new();
            for r in &mine {
                let mut of_seed: BTreeMap<Measure, Vec<f64>> = BTreeMap::new();
                for sample in r.report.placements.iter().flat_map(|p| &p.samples) {
                    for (k, v) in &sample.measures {
                        of_seed.entry(*k).or_default().push(*v);
                    }
                }
                for (k, values) in of_seed {
                    by_measure.entry(k).or_default().push(values);
                }
            }
            PointResult {
                point: point.name.clone(),
                task: point.task.name().into(),
                method: point.method.name(),
                settings: point.settings.clone(),
                seeds: mine.iter().map(|r| r.seed).collect(),
                measures: by_measure
                    .into_iter()
                    .filter_map(|(k, groups)| Some((k, seed_sample_bootstrap(&groups)?)))
                    .collect(),
            }
        })
        .collect()
}

/// `sweep.md`: per task a table with a row per grid point (its method, its grid values, the
/// seeds done and each measure's mean [95% interval]), then the failed jobs.
pub fn markdown(summary: &ReproduceSummary) -> String {
    let mut s = String::from("# Sweep\n\n");
    let _ = writeln!(s, "- command: `{}`", summary.command);
    let _ = writeln!(s, "- commit: `{}`", summary.commit);
    let _ = writeln!(
        s,
        "- CPU: {}; libtorch kernels: {}",
        summary.cpu, summary.libtorch_kernels
    );
    let _ = writeln!(s, "- wall time: {:.1} min", summary.wall_seconds / 60.0);
    let _ = writeln!(s, "- samples per placement: {}; every evaluated placement pooled; 95% two-level bootstrap intervals (seeds, then samples)\n", summary.samples);
    let mut tasks: Vec<&str> = summary.points.iter().map(|p| p.task.as_str()).collect();
    tasks.dedup();
    for task in tasks {
        let rows: Vec<&PointResult> = summary.points.iter().filter(|p| p.task == task).collect();
        let keys: Vec<&String> = rows[0].settings.keys().collect();
        let measures: Vec<&Measure> =
            rows.iter()
                .flat_map(|r| r.measures.keys())
                .fold(Vec::new(), |mut v, k| {
                    if !v.contains(&k) {
                        v.push(k);
                    }
                    v
                });
        let _ = writeln!(s, "## {task}\n");
        let mut header = vec!["point".to_string(), "method".into()];
        header.extend(keys.iter().map(|k| format!("`{k}`")));
        header.push("seeds".into());
        header.extend(measures.iter().map(|m| m.to_string()));
        let _ = writeln!(s, "| {} |", header.join(" | "));
        let _ = writeln!(s, "|{}", "---|".repeat(header.len()));
        for r in rows {
            let mut cells = vec![r.point.clone(), r.method.clone()];
            cells.extend(
                keys.iter()
                    .map(|k| r.settings.get(*k).cloned().unwrap_or_default()),
            );
            let seeds: Vec<String> = r.seeds.iter().map(u64::to_string).collect();
            cells.push(seeds.join(", "));
            cells.extend(measures.iter().map(|m| {
                r.measures.get(*m).map_or("—".into(), |iv| {
                    format!("{:.3} [{:.3}, {:.3}]", iv.mean, iv.low, iv.high)
                })
            }));
            let _ = writeln!(s, "| {} |", cells.join(" | "));
        }
        s.push('\n');
    }
    if !summary.failed_jobs.is_empty() {
        let _ = writeln!(s, "## Failed jobs\n\n| job | error | log |\n|---|---|---|");
        crate::report::failed_job_rows(&mut s, &summary.failed_jobs);
    }
    s
}
