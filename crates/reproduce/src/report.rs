//! What a reproduce writes from its jobs' outcomes: every raw measurement as CSV, the valve box
//! plot over all seeds (SVG), the cell intervals, and the Markdown report.

use hand_sim::{Measure, Task};
use std::fmt::Write as _;
use std::path::Path;

use crate::error::ReproduceError;
use crate::summary::{CellInterval, FailedJob, RanOn, ReproduceSummary, SeededReport};
use crate::verdicts::ClaimOverSeeds;
use gps_eval::claims::{abacus_yellow_only, bottle_successes, ClaimCheck};
use gps_eval::method::Method;
use gps_eval::report::{EvalReport, PlacementReport};
use gps_eval::stats::{seed_sample_bootstrap, Interval};
use gps_run::plots::{series_color, write_grouped_box_plot, BoxSeries};

/// The abacus target: the yellow bead pushed 8.4 cm, the others left in place (cm).
pub const ABACUS_TARGET_CM: [f64; 3] = [8.4, 0.0, 0.0];

fn split_name(p: &PlacementReport) -> &'static str {
    p.split.name()
}

/// Every raw measurement, one row per (task, method, training seed, placement, sample,
/// measure); `seed` is the evaluation sample's seed.
pub fn measurements_csv(reports: &[SeededReport]) -> String {
    let mut s = String::from("task,method,train_seed,placement,split,sample,seed,measure,value\n");
    for SeededReport {
        seed,
        point,
        report: r,
    } in reports
    {
        let method = point.clone().unwrap_or_else(|| r.method.name());
        for p in &r.placements {
            for (n, sample) in p.samples.iter().enumerate() {
                for (key, value) in &sample.measures {
                    let _ = writeln!(
                        s,
                        "{},{},{seed},{},{},{n},{},{key},{value}",
                        r.task,
                        method,
                        p.name,
                        split_name(p),
                        sample.seed
                    );
                }
            }
        }
    }
    s
}

/// The (task, method) pairs in report order, each with its reports by seed.
fn by_method(reports: &[SeededReport]) -> Vec<((Task, Method), Vec<&SeededReport>)> {
    let mut out: Vec<((Task, Method), Vec<&SeededReport>)> = Vec::new();
    for r in reports {
        let key = (r.report.task, r.report.method);
        match out.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(r),
            None => out.push((key, vec![r])),
        }
    }
    out
}

/// A placement's values of `measure`, one group per seed.
fn groups(reports: &[&SeededReport], placement: &str, measure: Measure) -> Vec<Vec<f64>> {
    reports
        .iter()
        .filter_map(|r| r.report.placements.iter().find(|p| p.name == placement))
        .map(|p| {
            p.samples
                .iter()
                .filter_map(|s| s.measures.get(&measure).copied())
                .collect()
        })
        .collect()
}

/// The intervals of every (task, method, placement, measure) over the seeds it was run at.
pub fn cell_intervals(reports: &[SeededReport]) -> Vec<CellInterval> {
    let mut out = Vec::new();
    for ((task, method), runs) in by_method(reports) {
        let Some(first) = runs.first() else { continue };
        let seeds: Vec<u64> = runs.iter().map(|r| r.seed).collect();
        for p in &first.report.placements {
            for measure in p.mean.keys() {
                if let Some(interval) = seed_sample_bootstrap(&groups(&runs, &p.name, *measure)) {
                    out.push(CellInterval {
                        task,
                        method,
                        placement: p.name.clone(),
                        measure: *measure,
                        seeds: seeds.clone(),
                        interval,
                    });
                }
            }
        }
    }
    out
}

/// The valve box plot: rotation per test placement (groups) for each valve method (series),
/// every seed's samples together.
pub fn write_valve_plot(path: &Path, reports: &[SeededReport]) -> Result<(), ReproduceError> {
    let valve: Vec<_> = by_method(reports)
        .into_iter()
        .filter(|((task, _), _)| *task == Task::Valve)
        .collect();
    let Some((_, first)) = valve.first() else {
        return Err(ReproduceError::NothingToPlot {
            what: "valve reports",
        });
    };
    let placements: Vec<String> = first[0]
        .report
        .placements
        .iter()
        .map(|p| p.name.clone())
        .collect();
    let series: Vec<BoxSeries> = valve
        .iter()
        .enumerate()
        .map(|(k, ((_, method), runs))| BoxSeries {
            name: method.name(),
            color: series_color(k),
            values: placements
                .iter()
                .map(|g| groups(runs, g, Measure::RotationDeg).concat())
                .collect(),
        })
        .collect();
    Ok(write_grouped_box_plot(
        path,
        "Valve: rotation from centre per placement, all seeds",
        "rotation (degrees)",
        &placements,
        &series,
        0.0,
    )?)
}

fn cell(p: &PlacementReport, measure: Measure) -> String {
    match (p.mean.get(&measure), p.std.get(&measure)) {
        (Some(m), Some(s)) => format!("{m:.1} ± {s:.1}"),
        _ => "–".into(),
    }
}

fn interval_cell(
    intervals: &[CellInterval],
    (task, method, placement, measure): (Task, Method, &str, Measure),
    scale: f64,
    decimals: usize,
) -> String {
    intervals
        .iter()
        .find(|c| {
            c.task == task && c.method == method && c.placement == placement && c.measure == measure
        })
        .map_or("–".into(), |c| {
            let Interval { mean, low, high } = c.interval;
            format!(
                "{:.d$} [{:.d$}, {:.d$}]",
                mean * scale,
                low * scale,
                high * scale,
                d = decimals
            )
        })
}

/// The Markdown report.
pub fn markdown(summary: &ReproduceSummary) -> String {
    let mut s = String::new();
    header(&mut s, summary);
    claims_over_seeds(&mut s, &summary.seeds, &summary.claims);
    across_seeds(&mut s, summary);
    for &seed in &summary.seeds {
        let reports: Vec<&EvalReport> = summary
            .reports
            .iter()
            .filter(|r| r.seed == seed)
            .map(|r| &r.report)
            .collect();
        let claims: Vec<ClaimCheck> = summary
            .claims
            .iter()
            .filter_map(|c| {
                let v = c.per_seed.iter().find(|v| v.seed == seed)?;
                Some(ClaimCheck {
                    task: c.task,
                    claim: c.claim.clone(),
                    holds: v.holds,
                    evidence: v.evidence.clone(),
                })
            })
            .collect();
        let _ = writeln!(s, "## Seed {seed}\n");
        seed_claims(&mut s, &claims);
        seed_tables(&mut s, &reports);
    }
    learning_curves(&mut s, summary);
    failures(&mut s, summary);
    timings(&mut s, summary);
    s
}

/// Each trained method's learning curves (`gps-cli plot`, written at the end of every
/// training into the job's run folder): the first seed's embedded, every seed's linked.
fn learning_curves(s: &mut String, summary: &ReproduceSummary) {
    let mut trained: Vec<(Task, Method)> = Vec::new();
    for r in &summary.reports {
        let (task, method) = (r.report.task, r.report.method);
        let is_trained = gps_eval::baselines::methods(task).iter().any(|m| {
            m.method == method && matches!(m.kind, gps_eval::baselines::MethodKind::Trained { .. })
        });
        if is_trained && !trained.contains(&(task, method)) {
            trained.push((task, method));
        }
    }
    if trained.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "## Learning curves
"
    );
    let path = |task: Task, method: Method, seed: u64| {
        format!("runs/{task}_{method}_seed{seed}/plots/learning_curves.svg")
    };
    for (task, method) in trained {
        let seeds: Vec<u64> = summary
            .reports
            .iter()
            .filter(|r| r.report.task == task && r.report.method == method)
            .map(|r| r.seed)
            .collect();
        let links: Vec<String> = seeds
            .iter()
            .map(|&seed| format!("[seed {seed}]({})", path(task, method, seed)))
            .collect();
        let _ = writeln!(
            s,
            "### {task} {method}

![{task} {method} seed {first}]({})

{}
",
            path(task, method, seeds[0]),
            links.join(" · "),
            first = seeds[0]
        );
    }
}

fn header(s: &mut String, summary: &ReproduceSummary) {
    let _ = writeln!(
        s,
        "# Reproduction of the paper's experiments on the simulated RBO Hand 2\n"
    );
    let _ = writeln!(s, "- command: `{}`", summary.command);
    let _ = writeln!(s, "- commit: `{}`", summary.commit);
    let _ = writeln!(
        s,
        "- CPU: {}; libtorch kernels: {}",
        summary.cpu, summary.libtorch_kernels
    );
    let _ = writeln!(
        s,
        "- total wall time: {:.1} min ({:.0} s), {}",
        summary.wall_seconds / 60.0,
        summary.wall_seconds,
        concurrency(summary)
    );
    let seeds: Vec<String> = summary.seeds.iter().map(u64::to_string).collect();
    let _ = writeln!(s, "- training seeds: {}", seeds.join(", "));
    let _ = writeln!(
        s,
        "- {} samples per placement and seed, each with its own seed (shared by all methods and training seeds at a placement); per-seed cells are mean ± standard deviation (divisor n)",
        summary.samples
    );
    let _ = writeln!(
        s,
        "- across seeds: mean over every seed's samples [95% interval: two-level percentile bootstrap, {} resamples, seeds drawn with replacement, then each drawn seed's samples]",
        gps_eval::stats::RESAMPLES
    );
    if summary.quick {
        let _ = writeln!(
            s,
            "- **quick mode**: {} training iteration(s) per run; this checks the pipeline, not the paper's claims",
            summary.training_iterations.unwrap_or(0)
        );
    }
    let mut beyond: Vec<String> = Vec::new();
    for r in &summary.reports {
        let method = r.report.method;
        if let Some(what) = method.extension() {
            let entry = format!("`{}` ({what})", method.name());
            if !beyond.contains(&entry) {
                beyond.push(entry);
            }
        }
    }
    if !beyond.is_empty() {
        let _ = writeln!(
            s,
            "- beyond the paper: {}; no claim of the paper is attached to them",
            beyond.join(", ")
        );
    }
    let _ = writeln!(s, "- raw measurements: `measurements.csv`, `results.json`; per job: `eval/<task>_<method>_seed<S>.json`, `runs/<task>_<method>_seed<S>/`, `logs/<task>_<method>_seed<S>.log`\n");
}

fn claims_over_seeds(s: &mut String, seeds: &[u64], claims: &[ClaimOverSeeds]) {
    let _ = writeln!(
        s,
        "## Claims\n\n| task | claim | holds at every seed | holds at seeds |\n|---|---|---|---|"
    );
    for c in claims {
        let at: Vec<String> = c.holds_at_seeds.iter().map(u64::to_string).collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} of {}: {} |",
            c.task,
            c.claim,
            if c.holds { "yes" } else { "**no**" },
            at.len(),
            seeds.len(),
            if at.is_empty() {
                "none".into()
            } else {
                at.join(", ")
            }
        );
    }
    let robust = claims.iter().filter(|c| c.holds).count();
    let _ = writeln!(
        s,
        "\n{robust} of {} claims hold at every seed; the numbers of each seed are in its section below (the evaluation and the thresholds were not tuned to them).\n",
        claims.len()
    );
}

/// The methods of `task` that have reports, in report order.
fn methods_of(summary: &ReproduceSummary, task: Task) -> Vec<Method> {
    by_method(&summary.reports)
        .into_iter()
        .filter(|((t, _), _)| *t == task)
        .map(|((_, m), _)| m)
        .collect()
}

/// The placements (name, split) of `task`'s first report.
fn placements_of(summary: &ReproduceSummary, task: Task) -> Vec<(String, &'static str)> {
    summary
        .reports
        .iter()
        .find(|r| r.report.task == task)
        .map(|r| {
            r.report
                .placements
                .iter()
                .map(|p| (p.name.clone(), split_name(p)))
                .collect()
        })
        .unwrap_or_default()
}

/// The across-seeds tables: the valve's (with its box plot), the generalization curves, the
/// abacus's and the bottle's.
fn across_seeds(s: &mut String, summary: &ReproduceSummary) {
    let _ = writeln!(s, "## Across seeds: mean [95% interval]\n");
    valve_across_seeds(s, summary);
    generalization_section(s, &summary.generalization);
    abacus_across_seeds(s, summary);
    bottle_across_seeds(s, summary);
}

fn valve_across_seeds(s: &mut String, summary: &ReproduceSummary) {
    let iv = &summary.intervals;
    let valve = methods_of(summary, Task::Valve);
    if !valve.is_empty() {
        let _ = writeln!(s, "### Valve: rotation from centre (degrees)\n");
        let _ = writeln!(s, "![valve rotation box plot](valve_rotation.svg)\n");
        let _ = writeln!(
            s,
            "| placement | split | {} |\n|---|---|{}",
            valve
                .iter()
                .map(|m| m.name())
                .collect::<Vec<_>>()
                .join(" | "),
            "---|".repeat(valve.len())
        );
        for (p, split) in placements_of(summary, Task::Valve) {
            let cells: Vec<String> = valve
                .iter()
                .map(|&m| interval_cell(iv, (Task::Valve, m, &p, Measure::RotationDeg), 1.0, 1))
                .collect();
            let _ = writeln!(s, "| {p} | {split} | {} |", cells.join(" | "));
        }
        s.push('\n');
    }
}

fn abacus_across_seeds(s: &mut String, summary: &ReproduceSummary) {
    let iv = &summary.intervals;
    let abacus = methods_of(summary, Task::Abacus);
    if !abacus.is_empty() {
        let _ = writeln!(s, "### Abacus: bead displacement (cm)\n");
        let _ = writeln!(
            s,
            "| placement | method | yellow | orange | red |\n|---|---|---|---|---|"
        );
        for (p, _) in placements_of(summary, Task::Abacus) {
            for &m in &abacus {
                let c = |bead| interval_cell(iv, (Task::Abacus, m, &p, bead), 1.0, 1);
                let _ = writeln!(
                    s,
                    "| {p} | {m} | {} | {} | {} |",
                    c(Measure::YellowCm),
                    c(Measure::OrangeCm),
                    c(Measure::RedCm)
                );
            }
        }
        s.push('\n');
    }
}

fn bottle_across_seeds(s: &mut String, summary: &ReproduceSummary) {
    let iv = &summary.intervals;
    let bottle = methods_of(summary, Task::Bottle);
    if !bottle.is_empty() {
        let ps = placements_of(summary, Task::Bottle);
        let _ = writeln!(
            s,
            "### Bottle: grasped and held through the lift (% of samples)\n"
        );
        let _ = writeln!(
            s,
            "| method | {} |\n|---|{}",
            ps.iter()
                .map(|(p, split)| format!("{p} ({split})"))
                .collect::<Vec<_>>()
                .join(" | "),
            "---|".repeat(ps.len())
        );
        for &m in &bottle {
            let cells: Vec<String> = ps
                .iter()
                .map(|(p, _)| interval_cell(iv, (Task::Bottle, m, p, Measure::Success), 100.0, 0))
                .collect();
            let _ = writeln!(s, "| {m} | {} |", cells.join(" | "));
        }
        s.push('\n');
    }
}

/// The generalization curves: each task's figure and its numbers, one row per offset.
fn generalization_section(s: &mut String, curves: &[gps_eval::generalization::TaskCurves]) {
    for c in curves {
        let Some(measure) = gps_eval::generalization::curve_measure(c.task) else {
            continue;
        };
        let file = gps_eval::generalization::TaskCurves::file_name(c.task);
        let _ = writeln!(
            s,
            "### Generalization curve: {} ({}), beyond the paper\n\n![{} generalization curve]({file})\n",
            c.task, measure.label, c.task
        );
        let names: Vec<&str> = c.series.iter().map(|x| x.method.as_str()).collect();
        let _ = writeln!(
            s,
            "| offset (cm) | {} |\n|---|{}",
            names.join(" | "),
            "---|".repeat(names.len())
        );
        let mut offsets: Vec<f64> = c
            .series
            .iter()
            .flat_map(|x| x.points.iter().map(|p| p.offset_cm))
            .collect();
        offsets.sort_by(f64::total_cmp);
        offsets.dedup();
        for o in offsets {
            let cells: Vec<String> = c
                .series
                .iter()
                .map(|x| match x.points.iter().find(|p| p.offset_cm == o) {
                    Some(p) => format!(
                        "{:.1} [{:.1}, {:.1}]",
                        p.interval.mean, p.interval.low, p.interval.high
                    ),
                    None => "–".into(),
                })
                .collect();
            let _ = writeln!(s, "| {o} | {} |", cells.join(" | "));
        }
        s.push('\n');
    }
}

fn seed_claims(s: &mut String, claims: &[ClaimCheck]) {
    let _ = writeln!(
        s,
        "### Claims\n\n| task | claim | holds | numbers |\n|---|---|---|---|"
    );
    for c in claims {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            c.task,
            c.claim,
            if c.holds { "yes" } else { "**no**" },
            c.evidence
        );
    }
    s.push('\n');
}

/// One seed's tables: the valve rotation, the abacus beads, the bottle successes.
fn seed_tables(s: &mut String, reports: &[&EvalReport]) {
    let of = |task: Task| -> Vec<&EvalReport> {
        reports.iter().copied().filter(|r| r.task == task).collect()
    };
    valve_seed_table(s, &of(Task::Valve));
    abacus_seed_tables(s, &of(Task::Abacus));
    bottle_seed_table(s, &of(Task::Bottle));
}

/// One seed's valve table: rotation per test placement, a column per method.
fn valve_seed_table(s: &mut String, valve: &[&EvalReport]) {
    if let Some(first) = valve.first() {
        let _ = writeln!(
            s,
            "### Valve: rotation from centre (degrees) per test placement\n"
        );
        let _ = writeln!(
            s,
            "| placement | {} |\n|---|{}",
            valve
                .iter()
                .map(|r| r.method.name())
                .collect::<Vec<_>>()
                .join(" | "),
            "---|".repeat(valve.len())
        );
        for (i, p) in first.placements.iter().enumerate() {
            let cells: Vec<String> = valve
                .iter()
                .map(|r| {
                    r.placements
                        .get(i)
                        .map_or("–".into(), |q| cell(q, Measure::RotationDeg))
                })
                .collect();
            let _ = writeln!(s, "| {} | {} |", p.name, cells.join(" | "));
        }
        s.push('\n');
    }
}

/// One seed's abacus tables: per placement the beads' displacements per method, with the
/// target.
fn abacus_seed_tables(s: &mut String, abacus: &[&EvalReport]) {
    if let Some(first) = abacus.first() {
        for (i, p) in first.placements.iter().enumerate() {
            let _ = writeln!(
                s,
                "### Abacus at {} (cm)\n\n| method | yellow | orange | red | yellow only |\n|---|---|---|---|---|",
                p.name
            );
            let [y, o, r] = ABACUS_TARGET_CM;
            let _ = writeln!(s, "| target | {y:.1} | {o:.1} | {r:.1} | |");
            for rep in abacus {
                if let Some(q) = rep.placements.get(i) {
                    let _ = writeln!(
                        s,
                        "| {} | {} | {} | {} | {} |",
                        rep.method,
                        cell(q, Measure::YellowCm),
                        cell(q, Measure::OrangeCm),
                        cell(q, Measure::RedCm),
                        if abacus_yellow_only(q) { "yes" } else { "no" }
                    );
                }
            }
            s.push('\n');
        }
    }
}

/// One seed's bottle table: per method and placement the samples that held the bottle.
fn bottle_seed_table(s: &mut String, bottle: &[&EvalReport]) {
    if let Some(first) = bottle.first() {
        let _ = writeln!(
            s,
            "### Bottle: samples that grasped and held the bottle through the lift\n"
        );
        let _ = writeln!(
            s,
            "| method | {} |\n|---|{}",
            first
                .placements
                .iter()
                .map(|p| format!("{} ({})", p.name, split_name(p)))
                .collect::<Vec<_>>()
                .join(" | "),
            "---|".repeat(first.placements.len())
        );
        for rep in bottle {
            let cells: Vec<String> = rep
                .placements
                .iter()
                .map(|p| {
                    let height = match (p.mean.get(&Measure::HeightM), p.std.get(&Measure::HeightM))
                    {
                        (Some(m), Some(sd)) => format!("{m:.3} ± {sd:.3}"),
                        _ => "–".into(),
                    };
                    format!(
                        "{}/{} (base height {height} m)",
                        bottle_successes(p),
                        p.samples.len()
                    )
                })
                .collect();
            let _ = writeln!(s, "| {} | {} |", rep.method, cells.join(" | "));
        }
        s.push('\n');
    }
}

fn failures(s: &mut String, summary: &ReproduceSummary) {
    if summary.failed_jobs.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "## Failed jobs\n\nTheir cells are missing above, and the claims that need them do not hold at their seeds. Run the same command again to retry them; finished jobs are kept.\n\n| job | error | log |\n|---|---|---|"
    );
    failed_job_rows(s, &summary.failed_jobs);
    s.push('\n');
}

/// One table row per failed job: its name, its error (pipes escaped) and its log.
pub fn failed_job_rows(s: &mut String, failed: &[FailedJob]) {
    for f in failed {
        let _ = writeln!(
            s,
            "| {} | {} | `{}` |",
            f.job,
            f.error.replace('|', "\\|"),
            f.log
        );
    }
}

/// How many jobs ran at once: a local pool's workers, or the Slurm array's size (the
/// cluster decides how many of its tasks run at once).
fn concurrency(summary: &ReproduceSummary) -> String {
    match summary.ran_on {
        RanOn::LocalPool => format!("{} jobs at a time", summary.workers),
        RanOn::SlurmArray => format!("as a Slurm array of {} tasks", summary.workers),
    }
}

fn timings(s: &mut String, summary: &ReproduceSummary) {
    let _ = writeln!(s, "## Time per job\n\n| task | method | seed | training (s) | evaluation (s) |\n|---|---|---|---|---|");
    let mut job_seconds = 0.0;
    for t in &summary.timings {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.1} | {:.1} |",
            t.task, t.method, t.seed, t.train_seconds, t.eval_seconds
        );
        job_seconds += t.train_seconds + t.eval_seconds;
    }
    let _ = writeln!(
        s,
        "\nTotal wall time: {:.0} s, {} (the jobs' own times add up to {:.0} s).",
        summary.wall_seconds,
        concurrency(summary),
        job_seconds
    );
}
