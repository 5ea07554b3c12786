//! `gps-cli plot RUN`: the figures of one training run, read from its log (`RUN/run.mcap`)
//! into `RUN/plots/`:
//!
//! - `learning_curves.svg`: per condition and iteration the samples' mean LfD cost, the
//!   trajectory update's KL against its budget ε, the dual η, the policy loss, and every task
//!   measure of the controllers' samples and of the policy's rollouts;
//! - `correspondence_<condition>.svg`: the correspondence weights w_{t,j} of that controller
//!   over time steps t and demonstrations j at the last iteration (a heat map), and the mean
//!   weight of each demonstration per iteration: the paper's mechanism, which demonstration
//!   each controller follows and how that settles.

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Deserialize;
use std::path::{Path, PathBuf};

use hand_sim::Measure;

use crate::atomic::write_atomic;
use crate::error::RunError;
use crate::iteration_log::{ConditionMetrics, Correspondence, IterationMetrics};
use crate::plots::series_color;
use crate::runlog::{mcap_path, McapLog};

/// What the figures are drawn from: every iteration's metrics and correspondence weights.
#[derive(Debug, Clone)]
pub struct RunHistory {
    pub metrics: Vec<IterationMetrics>,
    /// Per condition (in the order of the metrics), its messages in iteration order.
    pub correspondence: Vec<(String, Vec<Correspondence>)>,
}

fn parse<T: for<'de> Deserialize<'de>>(
    path: &Path,
    topic: &str,
    data: &[u8],
) -> Result<T, RunError> {
    serde_json::from_slice(data)
        .map_err(|e| RunError::file_because(path, format!("topic {topic}: unexpected message"), e))
}

/// Reads the metrics and correspondence weights of every iteration in `run`'s log.
pub fn read_history(run: &Path) -> Result<RunHistory, RunError> {
    let path = mcap_path(run);
    if !path.exists() {
        return Err(RunError::file(
            &path,
            "not a training run with a log: no such file",
        ));
    }
    let log = McapLog::read(&path)?;
    let mut metrics = Vec::new();
    let mut correspondence: Vec<(String, Vec<Correspondence>)> = Vec::new();
    for (topic, _, data) in log.messages() {
        if topic == "/metrics" {
            metrics.push(parse::<IterationMetrics>(&path, topic, data)?);
        } else if topic.starts_with("/correspondence/") {
            let c: Correspondence = parse(&path, topic, data)?;
            match correspondence.iter_mut().find(|(n, _)| *n == c.condition) {
                Some((_, list)) => list.push(c),
                None => correspondence.push((c.condition.clone(), vec![c])),
            }
        }
    }
    if metrics.is_empty() {
        return Err(RunError::file(
            &path,
            "not a training run with a log: no /metrics message",
        ));
    }
    Ok(RunHistory {
        metrics,
        correspondence,
    })
}

/// The task measures that appear in the metrics, in the order of their names.
fn measure_names(history: &RunHistory) -> Vec<Measure> {
    let mut names: Vec<Measure> = history
        .metrics
        .iter()
        .flat_map(|m| m.conditions.iter())
        .flat_map(|c| c.measures.keys().chain(c.policy_measures.keys()))
        .cloned()
        .collect();
    names.sort();
    names.dedup();
    names
}

/// One line of a panel: its legend name, colour, whether dashed, and (x, y) points.
struct Line {
    name: String,
    color: RGBColor,
    dashed: bool,
    points: Vec<(f64, f64)>,
}

/// Dashes a polyline into segments of about `dash` x units (for the reference lines).
fn dashes(points: &[(f64, f64)], dash: f64) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        let n = (((b.0 - a.0).abs() / dash).ceil() as usize).max(1);
        for i in (0..n).step_by(2) {
            let f = |s: f64| (a.0 + s * (b.0 - a.0), a.1 + s * (b.1 - a.1));
            out.push(vec![
                f(i as f64 / n as f64),
                f(((i + 1) as f64 / n as f64).min(1.0)),
            ]);
        }
    }
    out
}

/// Draws one panel of lines over iterations; `log_y` when every value is positive.
fn draw_panel(
    area: &DrawingArea<SVGBackend, Shift>,
    title: &str,
    y_desc: &str,
    lines: &[Line],
    iterations: usize,
    log_y: bool,
) -> Result<(), String> {
    let values = lines.iter().flat_map(|l| l.points.iter().map(|p| p.1));
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (0.0, 1.0) };
    let x_range = 0f64..(iterations.max(2) - 1) as f64;
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(65);
    let e = |e: &dyn std::fmt::Display| e.to_string();
    if log_y && lo > 0.0 {
        let mut chart = builder
            .build_cartesian_2d(x_range, (lo * 0.8..hi * 1.25).log_scale())
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc("iteration")
            .y_desc(y_desc)
            .y_label_formatter(&|v| log_tick(*v))
            .draw()
            .map_err(|x| e(&x))?;
        draw_lines(&mut chart, lines)
    } else {
        let pad = ((hi - lo) * 0.08).max(1e-6);
        let mut chart = builder
            .build_cartesian_2d(x_range, lo - pad..hi + pad)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc("iteration")
            .y_desc(y_desc)
            .draw()
            .map_err(|x| e(&x))?;
        draw_lines(&mut chart, lines)
    }
}

/// A log axis' tick label: plain for 0.01..1000, else in scientific notation (1e-6).
fn log_tick(v: f64) -> String {
    if (0.01..1000.0).contains(&v.abs()) {
        let text = format!("{v:.3}");
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{v:.0e}")
    }
}

fn draw_lines<'a, 'b: 'a, Y: plotters::coord::ranged1d::Ranged<ValueType = f64>>(
    chart: &mut ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, Y>>,
    lines: &[Line],
) -> Result<(), String> {
    for line in lines {
        let color = line.color;
        let style = color.stroke_width(2);
        let drawn = if line.dashed {
            chart.draw_series(
                dashes(&line.points, 0.25)
                    .into_iter()
                    .map(move |seg| PathElement::new(seg, style)),
            )
        } else {
            chart.draw_series(std::iter::once(PathElement::new(
                line.points.clone(),
                style,
            )))
        }
        .map_err(|e| e.to_string())?;
        let dashed = line.dashed;
        drawn.label(line.name.as_str()).legend(move |(x, y)| {
            let end = if dashed { x + 8 } else { x + 18 };
            PathElement::new(vec![(x, y), (end, y)], color.stroke_width(2))
        });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| e.to_string())
}

/// Per condition, the points (iteration, value) of `f` where it is finite.
fn per_condition(
    history: &RunHistory,
    f: impl Fn(&ConditionMetrics) -> Option<f64>,
) -> Vec<(String, Vec<(f64, f64)>)> {
    let names: Vec<String> = history.metrics[0]
        .conditions
        .iter()
        .map(|c| c.name.clone())
        .collect();
    names
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let points = history
                .metrics
                .iter()
                .filter_map(|m| {
                    let v = f(m.conditions.get(i)?)?;
                    v.is_finite().then_some((m.iteration as f64, v))
                })
                .collect();
            (name.clone(), points)
        })
        .collect()
}

fn solid(lines: Vec<(String, Vec<(f64, f64)>)>) -> Vec<Line> {
    lines
        .into_iter()
        .enumerate()
        .map(|(k, (name, points))| Line {
            name,
            color: series_color(k),
            dashed: false,
            points,
        })
        .collect()
}

/// A panel of the learning curves: title, y axis, lines, log scale.
type Panel = (String, String, Vec<Line>, bool);

/// The panels of the learning curves: the samples' cost, the KL of the update against its
/// budget ([`kl_panel`]), η, the policy loss ([`policy_loss_panel`]), then one panel per
/// task measure ([`measure_panel`]).
fn learning_panels(history: &RunHistory) -> Vec<Panel> {
    let mut panels = vec![
        (
            "mean LfD cost of the samples".to_string(),
            "cost".to_string(),
            solid(per_condition(history, |c| Some(c.mean_cost))),
            true,
        ),
        kl_panel(history),
        (
            "dual variable η".into(),
            "η".into(),
            solid(per_condition(history, |c| Some(c.eta))),
            true,
        ),
        policy_loss_panel(history),
    ];
    for measure in measure_names(history) {
        panels.push(measure_panel(history, measure));
    }
    panels
}

/// `lines` followed by a dashed line per condition, in the condition's colour, named
/// "NAME SUFFIX".
fn push_dashed(lines: &mut Vec<Line>, dashed: Vec<(String, Vec<(f64, f64)>)>, suffix: &str) {
    for (k, (name, points)) in dashed.into_iter().enumerate() {
        lines.push(Line {
            name: format!("{name} {suffix}"),
            color: series_color(k),
            dashed: true,
            points,
        });
    }
}

/// Each condition's KL of the trajectory update (solid) against its budget (dashed).
fn kl_panel(history: &RunHistory) -> Panel {
    let mut lines = solid(per_condition(history, |c| Some(c.kl)));
    push_dashed(
        &mut lines,
        per_condition(history, |c| Some(c.kl_budget)),
        "budget",
    );
    (
        "KL of the trajectory update (dashed: budget)".into(),
        "KL (nats)".into(),
        lines,
        true,
    )
}

/// The policy loss of the iterations that updated the policy.
fn policy_loss_panel(history: &RunHistory) -> Panel {
    (
        "policy loss".into(),
        "loss".into(),
        vec![Line {
            name: "policy".into(),
            color: series_color(0),
            dashed: false,
            points: history
                .metrics
                .iter()
                .filter_map(|m| {
                    let loss = m.policy_loss.filter(|l| l.is_finite())?;
                    Some((m.iteration as f64, loss))
                })
                .collect(),
        }],
        true,
    )
}

/// One task measure per condition: the controller samples' mean (solid) and the policy's
/// (dashed), on a linear scale.
fn measure_panel(history: &RunHistory, measure: Measure) -> Panel {
    let mut lines = solid(per_condition(history, |c| {
        c.measures.get(&measure).copied()
    }));
    for line in &mut lines {
        line.name = format!("{} samples", line.name);
    }
    push_dashed(
        &mut lines,
        per_condition(history, |c| c.policy_measures.get(&measure).copied()),
        "policy",
    );
    (
        format!("{measure} (solid: controller samples, dashed: policy)"),
        measure_unit(measure),
        lines,
        false,
    )
}

/// The axis label of a task measure: its name with its unit.
fn measure_unit(measure: Measure) -> String {
    match measure {
        Measure::RotationDeg => format!("{measure} (°)"),
        Measure::YellowCm | Measure::OrangeCm | Measure::RedCm => format!("{measure} (cm)"),
        Measure::HeightM => format!("{measure} (m)"),
        Measure::Success => measure.to_string(),
    }
}

/// The SVG of the learning curves.
pub fn learning_curves_svg(history: &RunHistory) -> Result<String, RunError> {
    let panels = learning_panels(history);
    let rows = panels.len().div_ceil(2);
    let iterations = history.metrics.len();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1200, 330 * rows as u32)).into_drawing_area();
        let err = |e: String| RunError::Figure(format!("plotting learning curves: {e}"));
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        let areas = root.split_evenly((rows, 2));
        for ((title, y_desc, lines, log_y), area) in panels.iter().zip(&areas) {
            draw_panel(area, title, y_desc, lines, iterations, *log_y).map_err(err)?;
        }
        root.present().map_err(|e| err(e.to_string()))?;
    }
    Ok(svg)
}

/// A white-to-blue colour for a weight in [0, 1].
fn weight_color(w: f64) -> RGBColor {
    let w = w.clamp(0.0, 1.0);
    let mix = |a: f64, b: f64| (a + w * (b - a)).round() as u8;
    RGBColor(mix(255.0, 8.0), mix(255.0, 48.0), mix(255.0, 107.0))
}

/// The SVG of one condition's correspondence weights.
pub fn correspondence_svg(
    condition: &str,
    messages: &[Correspondence],
) -> Result<String, RunError> {
    let err = |e: String| RunError::Figure(format!("plotting correspondence of {condition}: {e}"));
    let last = messages.last().ok_or_else(|| err("no messages".into()))?;
    let (steps, demos) = (last.weights.len(), last.demos.len());
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1200, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        let (left, right) = root.split_horizontally(620);
        let mut heat = ChartBuilder::on(&left)
            .caption(
                format!(
                    "{condition}: weights w(t, demo) at iteration {} (white 0, blue 1)",
                    last.iteration
                ),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(170)
            .build_cartesian_2d(0f64..steps as f64, 0f64..demos as f64)
            .map_err(|e| err(e.to_string()))?;
        let names = last.demos.clone();
        heat.configure_mesh()
            .disable_mesh()
            .x_desc("time step")
            .y_labels(demos * 2 + 1)
            .y_label_formatter(&|y| {
                let j = y.floor() as usize;
                let centred = (y - j as f64 - 0.5).abs() < 1e-9;
                if centred {
                    names.get(j).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            })
            .draw()
            .map_err(|e| err(e.to_string()))?;
        let cells = last.weights.iter().enumerate().flat_map(|(t, row)| {
            row.iter().enumerate().map(move |(j, &w)| {
                Rectangle::new(
                    [(t as f64, j as f64), (t as f64 + 1.0, j as f64 + 1.0)],
                    weight_color(w).filled(),
                )
            })
        });
        heat.draw_series(cells).map_err(|e| err(e.to_string()))?;
        let lines: Vec<Line> = (0..demos)
            .map(|j| Line {
                name: last.demos[j].clone(),
                color: series_color(j),
                dashed: false,
                points: messages
                    .iter()
                    .filter_map(|m| Some((m.iteration as f64, *m.mean_weights.get(j)?)))
                    .collect(),
            })
            .collect();
        draw_panel(
            &right,
            &format!("{condition}: mean weight per demonstration"),
            "mean weight over time steps",
            &lines,
            messages.len(),
            false,
        )
        .map_err(err)?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    Ok(svg)
}

/// Writes every figure of `run` into `run/plots/` and returns their paths.
pub fn write_plots(run: &Path) -> Result<Vec<PathBuf>, RunError> {
    let history = read_history(run)?;
    let dir = run.join("plots");
    std::fs::create_dir_all(&dir).map_err(|e| RunError::file_because(&dir, "cannot create", e))?;
    let mut written = Vec::new();
    let path = dir.join("learning_curves.svg");
    write_atomic(&path, learning_curves_svg(&history)?.as_bytes())?;
    written.push(path);
    for (condition, messages) in &history.correspondence {
        let path = dir.join(format!("correspondence_{condition}.svg"));
        write_atomic(&path, correspondence_svg(condition, messages)?.as_bytes())?;
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `/metrics` message of iteration `k` with one condition and `policy_loss` as given.
    fn metrics(k: usize, policy_loss: &str) -> IterationMetrics {
        let text = format!(
            r#"{{"iteration": {k}, "policy_loss": {policy_loss},
               "wall_seconds": {{"sampling": 1.0, "dynamics_fit": 1.0,
                                 "trajectory_optimisation": 1.0, "policy_training": 1.0,
                                 "policy_linearisation": 1.0}},
               "conditions": [{{"name": "c", "mean_cost": 1.0, "kl": 0.1, "kl_budget": 0.2,
                                "update_rejected": false, "rejection": null,
                                "eta": 1.0, "step_multiplier": 1.0, "policy_kl": 0.0,
                                "measures": {{}}, "policy_measures": {{}},
                                "controller_mean_measures": {{}}}}]}}"#
        );
        serde_json::from_str(&text).unwrap()
    }

    /// The policy loss of an iteration that did not update the policy is null in the log and
    /// has no point on the curve; a number, as every log before null was allowed holds
    /// (0 for that iteration), still reads.
    #[test]
    fn a_null_policy_loss_reads_and_leaves_a_gap_in_the_curve() {
        let history = RunHistory {
            metrics: vec![metrics(0, "null"), metrics(1, "0.5"), metrics(2, "0")],
            correspondence: Vec::new(),
        };
        assert_eq!(history.metrics[0].policy_loss, None);
        assert_eq!(history.metrics[2].policy_loss, Some(0.0));
        let panels = learning_panels(&history);
        let (_, _, lines, _) = panels
            .iter()
            .find(|(title, ..)| title == "policy loss")
            .unwrap();
        assert_eq!(lines[0].points, [(1.0, 0.5), (2.0, 0.0)]);
        learning_curves_svg(&history).unwrap();
    }
}
