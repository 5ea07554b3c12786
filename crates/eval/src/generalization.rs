//! The generalization curve, which the paper does not have: a method's success measure as the
//! hand moves along the task's placement axis (valve: the wrist along the lever; bottle: the
//! bottle along the palm), each offset with its mean and 95% interval, and the task's
//! training, validation and test placements marked on the axis. `gps-cli eval --offsets`
//! draws one method's curve (interval over its samples); `reproduce` draws every method's
//! (interval over training seeds and samples).
//!
//! It shows what a table of a few placements hides: whether a policy's success between its
//! training placements is a plateau (it generalizes) or a set of spikes at the placements it
//! was trained at (it memorised them).

use plotters::prelude::*;
use std::path::Path;

use crate::error::EvalError;
use crate::report::EvalReport;
use crate::stats::{seed_sample_bootstrap, Interval};
use gps_run::atomic::write_atomic;
use gps_run::error::Cause;
use hand_sim::{Measure, Task};
use lfd_core::Split;

/// The most offsets one curve takes (a typo such as a step of 0.0001 would otherwise run
/// millions of rollouts).
pub const MAX_OFFSETS: usize = 401;

/// `--offsets`: the offsets along the placement axis, in cm, as `START:STOP:STEP` (every
/// START + k STEP up to STOP, e.g. `-4.5:4.5:0.5`) or a comma list (`-3.25,0.75`).
#[derive(Debug, Clone, PartialEq)]
pub struct Offsets(Vec<f64>);

impl Offsets {
    /// The offsets in metres, as the scene takes them.
    pub fn metres(&self) -> Vec<f64> {
        self.0.iter().map(|cm| cm / 100.0).collect()
    }
}

fn number(word: &str) -> Result<f64, String> {
    word.trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| format!("`{word}` is not a finite number of cm"))
}

impl std::str::FromStr for Offsets {
    type Err = String;

    fn from_str(text: &str) -> Result<Offsets, String> {
        let expected = "expected START:STOP:STEP in cm (e.g. -4.5:4.5:0.5) or a comma list \
                        (e.g. -3.25,0.75)";
        let parts: Vec<&str> = text.split(':').collect();
        let values = match parts.as_slice() {
            [start, stop, step] => {
                let (start, stop, step) = (number(start)?, number(stop)?, number(step)?);
                if step <= 0.0 || stop < start {
                    return Err(format!(
                        "`{text}`: STEP must be positive and STOP at least START; {expected}"
                    ));
                }
                // The 1e-9 keeps STOP in the range when (STOP - START) / STEP rounds below
                // an integer.
                let n = ((stop - start) / step + 1e-9).floor() as usize + 1;
                if n > MAX_OFFSETS {
                    return Err(format!(
                        "`{text}` makes {n} offsets, more than {MAX_OFFSETS}; {expected}"
                    ));
                }
                (0..n)
                    .map(|k| ((start + k as f64 * step) * 1e6).round() / 1e6)
                    .collect()
            }
            [list] => list
                .split(',')
                .map(number)
                .collect::<Result<Vec<f64>, String>>()
                .map_err(|e| format!("{e}; {expected}"))?,
            _ => return Err(format!("`{text}`: {expected}")),
        };
        if values.len() > MAX_OFFSETS {
            return Err(format!("more than {MAX_OFFSETS} offsets; {expected}"));
        }
        Ok(Offsets(values))
    }
}

/// The offsets (cm) of `reproduce`'s generalization curve of `task`: the valve's wrist every
/// 0.5 cm over ±4.5 cm (from beyond train_cw to train_ccw), the bottle every 0.5 cm over
/// ±2.5 cm (its training, validation and test placements but the far `train_offset`). None
/// for the abacus.
pub fn reproduce_offsets(task: Task) -> Option<Offsets> {
    let range = match task {
        Task::Valve => "-4.5:4.5:0.5",
        Task::Bottle => "-2.5:2.5:0.5",
        Task::Abacus => return None,
    };
    Some(range.parse().expect("the reproduce ranges parse"))
}

/// Every method's curve on one task, as `reproduce` draws it into `generalization_<task>.svg`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TaskCurves {
    pub task: Task,
    pub series: Vec<CurveSeries>,
}

impl TaskCurves {
    /// The file the curves are drawn into, in the reproduce's output folder.
    pub fn file_name(task: Task) -> String {
        format!("generalization_{task}.svg")
    }
}

/// What the curve of `task` plots: its measure, the y axis's label, the factor from a
/// sample's value to the plotted one, and the claims' success line (valve 20°, bottle 90%).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveMeasure {
    pub measure: Measure,
    pub label: &'static str,
    pub scale: f64,
    pub success_line: f64,
}

/// The curve's measure of `task`; the abacus has no placement axis and so no curve.
pub fn curve_measure(task: Task) -> Option<CurveMeasure> {
    match task {
        Task::Valve => Some(CurveMeasure {
            measure: Measure::RotationDeg,
            label: "rotation from centre (deg)",
            scale: 1.0,
            success_line: 20.0,
        }),
        Task::Bottle => Some(CurveMeasure {
            measure: Measure::Success,
            label: "grasped and held (% of samples)",
            scale: 100.0,
            success_line: 90.0,
        }),
        Task::Abacus => None,
    }
}

/// One offset of a curve: its offset (cm) and the mean with its 95% interval.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CurvePoint {
    pub offset_cm: f64,
    #[serde(flatten)]
    pub interval: Interval,
}

/// One method's curve.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CurveSeries {
    pub method: String,
    pub points: Vec<CurvePoint>,
}

/// The offset (cm) of a placement named by [`hand_sim::scene::offset_placement_name`].
fn offset_of_name(name: &str) -> Option<f64> {
    name.strip_prefix("offset_")?.parse().ok()
}

/// The curve of `method` from the evaluation reports of its training seeds at the offset
/// placements (one report per seed): per offset, the mean over every seed's samples and its
/// two-level bootstrap interval (seeds, then samples; [`seed_sample_bootstrap`]). With one
/// report it is the ordinary bootstrap over that report's samples.
pub fn series(method: &str, reports: &[&EvalReport], measure: CurveMeasure) -> CurveSeries {
    let mut offsets: Vec<f64> = reports
        .iter()
        .flat_map(|r| r.placements.iter())
        .filter(|p| p.split == Split::Offset)
        .filter_map(|p| offset_of_name(&p.name))
        .collect();
    offsets.sort_by(f64::total_cmp);
    offsets.dedup();
    let points = offsets
        .into_iter()
        .filter_map(|offset_cm| {
            let groups: Vec<Vec<f64>> = reports
                .iter()
                .map(|r| {
                    r.placements
                        .iter()
                        .filter(|p| offset_of_name(&p.name) == Some(offset_cm))
                        .flat_map(|p| p.samples.iter())
                        .filter_map(|s| s.measures.get(&measure.measure))
                        .map(|v| v * measure.scale)
                        .collect()
                })
                .collect();
            seed_sample_bootstrap(&groups).map(|interval| CurvePoint {
                offset_cm,
                interval,
            })
        })
        .collect();
    CurveSeries {
        method: method.to_string(),
        points,
    }
}

/// A named placement of the task drawn on the curve's axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Mark {
    pub name: String,
    pub split: Split,
    pub offset_cm: f64,
}

/// The task's own placements (training, validation, test) at their offsets along the axis.
/// The bottle's `train_offset` (6 cm) lies off a curve of a few cm and is drawn only when
/// the curve reaches it.
pub fn marks(task: Task) -> Vec<Mark> {
    hand_sim::scene::placements(task)
        .iter()
        .filter_map(|p| {
            hand_sim::scene::axis_offset_m(task, p).map(|m| Mark {
                name: p.name.clone(),
                split: p.split,
                offset_cm: (m * 1e4).round() / 100.0,
            })
        })
        .collect()
}

fn mark_style(split: Split) -> (RGBColor, &'static str) {
    match split {
        Split::Train => (RGBColor(0x20, 0x20, 0x20), "training placement"),
        Split::ExtraTrain => (RGBColor(0xBC, 0xBD, 0x22), "extra training"),
        Split::Validation => (RGBColor(0x2C, 0xA0, 0x2C), "validation placement"),
        Split::Test => (RGBColor(0xD6, 0x27, 0x28), "test placement"),
        Split::Offset => (RGBColor(0x90, 0x90, 0x90), "offset"),
    }
}

/// The SVG text of the curves of `series` on `task`: per method its means joined by a line,
/// its 95% intervals as a translucent band; the success line dashed; each placement of
/// `marks` inside the offsets' range as a vertical tick line coloured by its split and
/// labelled with its name.
pub fn curve_svg(
    task: Task,
    title: &str,
    series: &[CurveSeries],
    marks: &[Mark],
) -> Result<String, EvalError> {
    let err = |source: Cause| EvalError::Figure {
        title: title.to_string(),
        source,
    };
    let measure =
        curve_measure(task).ok_or_else(|| err(format!("task {task} has no curve").into()))?;
    let points = || series.iter().flat_map(|s| s.points.iter());
    if points().next().is_none() {
        return Err(err("no curve has a point".into()));
    }
    let (x_lo, x_hi) = points().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
        (lo.min(p.offset_cm), hi.max(p.offset_cm))
    });
    let (x_lo, x_hi) = (x_lo - 0.25, x_hi + 0.25);
    let y_hi = points()
        .map(|p| p.interval.high)
        .fold(measure.success_line, f64::max);
    let y_lo = points().map(|p| p.interval.low).fold(0.0, f64::min);
    let y_range = (y_lo - 0.05 * (y_hi - y_lo).max(1.0))..(y_hi * 1.25 + 1.0);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.into()))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .margin_top(30)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(x_lo..x_hi, y_range.clone())
            .map_err(|e| err(e.into()))?;
        let x_desc = match task {
            Task::Bottle => "bottle along the palm from its standard place (cm)",
            _ => "wrist along the lever from the valve's axis (cm)",
        };
        chart
            .configure_mesh()
            .max_light_lines(1)
            .x_desc(x_desc)
            .y_desc(measure.label)
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(|e| err(e.into()))?;
        for mark in marks
            .iter()
            .filter(|m| (x_lo..=x_hi).contains(&m.offset_cm))
        {
            let (color, _) = mark_style(mark.split);
            let x = mark.offset_cm;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x, y_range.start), (x, y_range.end)],
                    color.mix(0.5).stroke_width(1),
                )))
                .map_err(|e| err(e.into()))?;
            let style = ("sans-serif", 12).into_font().color(&color);
            chart
                .draw_series(std::iter::once(Text::new(
                    mark.name.clone(),
                    (x, y_range.end - 0.02 * (y_range.end - y_range.start)),
                    style.transform(FontTransform::Rotate90),
                )))
                .map_err(|e| err(e.into()))?;
        }
        let line = measure.success_line;
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x_lo, line), (x_hi, line)],
                6,
                4,
                BLACK.mix(0.6).stroke_width(1),
            ))
            .map_err(|e| err(e.into()))?;
        for (k, s) in series.iter().enumerate() {
            let color = gps_run::plots::series_color(k);
            let band: Vec<(f64, f64)> = s
                .points
                .iter()
                .map(|p| (p.offset_cm, p.interval.high))
                .chain(s.points.iter().rev().map(|p| (p.offset_cm, p.interval.low)))
                .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(band, color.mix(0.2).filled())))
                .map_err(|e| err(e.into()))?;
            let means: Vec<(f64, f64)> = s
                .points
                .iter()
                .map(|p| (p.offset_cm, p.interval.mean))
                .collect();
            chart
                .draw_series(LineSeries::new(means.clone(), color.stroke_width(2)))
                .map_err(|e| err(e.into()))?
                .label(s.method.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
            chart
                .draw_series(means.into_iter().map(|p| Circle::new(p, 3, color.filled())))
                .map_err(|e| err(e.into()))?;
        }
        gps_run::plots::draw_series_legend(&mut chart).map_err(|e| err(e.into()))?;
        for (i, split) in Split::FIXED.into_iter().enumerate() {
            let (color, text) = mark_style(split);
            root.draw(&Text::new(
                format!("| {text}"),
                (80 + 190 * i as i32, 6),
                ("sans-serif", 13).into_font().color(&color),
            ))
            .map_err(|e| err(e.into()))?;
        }
        root.present().map_err(|e| err(e.into()))?;
    }
    Ok(svg)
}

/// Writes [`curve_svg`] to `path` atomically.
pub fn write_curve(
    path: &Path,
    task: Task,
    title: &str,
    series: &[CurveSeries],
) -> Result<(), EvalError> {
    let svg = curve_svg(task, title, series, &marks(task))?;
    Ok(write_atomic(path, svg.as_bytes())?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_parse_ranges_and_lists_and_refuse_bad_ones() {
        let r: Offsets = "-4.5:4.5:0.5".parse().unwrap();
        assert_eq!(r.0.len(), 19);
        assert_eq!((r.0[0], r.0[18]), (-4.5, 4.5));
        assert_eq!(r.0[9], 0.0);
        let r: Offsets = "0:1:0.1".parse().unwrap();
        assert_eq!(r.0.len(), 11, "STOP stays in despite rounding: {:?}", r.0);
        let l: Offsets = "-3.25,0.75".parse().unwrap();
        assert_eq!(l.0, [-3.25, 0.75]);
        assert_eq!(l.metres(), [-0.0325, 0.0075]);
        for bad in [
            "",
            "a",
            "1:0:0.5",
            "0:1:0",
            "0:1:-1",
            "1:2",
            "0:1000:0.1",
            "1,x",
        ] {
            let e = bad.parse::<Offsets>().unwrap_err();
            assert!(
                e.contains("expected") || e.contains("more than"),
                "{bad}: {e}"
            );
        }
    }

    fn report(values: &[(f64, Vec<f64>)]) -> EvalReport {
        EvalReport {
            task: Task::Valve,
            method: crate::method::Method::Ours,
            run: "r".into(),
            placements: values
                .iter()
                .map(|(cm, v)| crate::report::PlacementReport {
                    name: hand_sim::scene::offset_placement_name(cm / 100.0),
                    split: Split::Offset,
                    samples: v
                        .iter()
                        .map(|&x| crate::report::SampleReport {
                            seed: 0,
                            measures: [(Measure::RotationDeg, x)].into(),
                            trace: None,
                        })
                        .collect(),
                    mean: Default::default(),
                    std: Default::default(),
                })
                .collect(),
        }
    }

    #[test]
    fn a_series_has_one_point_per_offset_with_the_mean_over_seeds() {
        let m = curve_measure(Task::Valve).unwrap();
        let a = report(&[(-1.5, vec![10.0, 20.0]), (0.5, vec![0.0, 0.0])]);
        let b = report(&[(-1.5, vec![30.0, 40.0]), (0.5, vec![2.0, 2.0])]);
        let s = series("ours", &[&a, &b], m);
        assert_eq!(s.points.len(), 2);
        assert_eq!(s.points[0].offset_cm, -1.5);
        assert_eq!(s.points[0].interval.mean, 25.0);
        assert!(s.points[0].interval.low < 25.0 && s.points[0].interval.high > 25.0);
        assert_eq!(s.points[1].interval.mean, 1.0);
        let svg = curve_svg(Task::Valve, "t", &[s], &marks(Task::Valve)).unwrap();
        assert!(svg.contains("\nours\n"), "legend names the method");
        // Marks inside [-1.75, 0.75] only: test_b (-1.5), test_c (0), val_c (-0.75), val_d
        // (0.75); train_cw (-4.5) lies outside.
        for name in ["test_b", "test_c", "val_c", "val_d"] {
            assert!(svg.contains(&format!("\n{name}\n")), "{name} marked");
        }
        assert!(!svg.contains("\ntrain_cw\n"));
    }

    #[test]
    fn the_valve_marks_sit_at_the_wrist_offsets_and_the_abacus_has_none() {
        let marks = marks(Task::Valve);
        let at = |n: &str| marks.iter().find(|m| m.name == n).unwrap().offset_cm;
        assert_eq!(
            (at("train_cw"), at("train_ccw"), at("train_elsewhere")),
            (-4.5, 4.5, 1.5)
        );
        assert_eq!(
            (at("test_a"), at("val_a"), at("val_f")),
            (-3.0, -3.75, 3.75)
        );
        assert!(curve_measure(Task::Abacus).is_none());
        assert!(super::marks(Task::Abacus).is_empty());
    }
}
