//! Report figures: Tukey box-plot statistics and the valve's box plot of rotation per test
//! placement and method, drawn with plotters' SVG backend.

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

use crate::atomic::write_atomic;
use crate::error::RunError;

/// Tukey box-plot statistics of a set of values.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxStats {
    /// Quartiles q1 ≤ median ≤ q3 by linear interpolation between order statistics:
    /// q(p) = x_(⌊h⌋) + (h - ⌊h⌋)(x_(⌊h⌋+1) - x_(⌊h⌋)), h = p (n - 1), 0-based.
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    /// The most extreme values within [q1 - 1.5 IQR, q3 + 1.5 IQR], IQR = q3 - q1.
    pub whisker_low: f64,
    pub whisker_high: f64,
    /// Values outside the whiskers, in ascending order.
    pub outliers: Vec<f64>,
}

impl BoxStats {
    /// The statistics of `values`; `None` when it is empty or holds a non-finite value.
    pub fn new(values: &[f64]) -> Option<BoxStats> {
        if values.is_empty() || values.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let mut x = values.to_vec();
        x.sort_by(f64::total_cmp);
        let quantile = |p: f64| {
            let h = p * (x.len() - 1) as f64;
            let lo = h.floor() as usize;
            let hi = (lo + 1).min(x.len() - 1);
            x[lo] + (h - lo as f64) * (x[hi] - x[lo])
        };
        let (q1, median, q3) = (quantile(0.25), quantile(0.5), quantile(0.75));
        let iqr = q3 - q1;
        let (fence_low, fence_high) = (q1 - 1.5 * iqr, q3 + 1.5 * iqr);
        let inside = || {
            x.iter()
                .copied()
                .filter(|v| (fence_low..=fence_high).contains(v))
        };
        let whisker_low = inside().next().unwrap_or(q1);
        let whisker_high = inside().next_back().unwrap_or(q3);
        let outliers = x
            .iter()
            .copied()
            .filter(|v| !(fence_low..=fence_high).contains(v))
            .collect();
        Some(BoxStats {
            q1,
            median,
            q3,
            whisker_low,
            whisker_high,
            outliers,
        })
    }
}

/// One series of a grouped box plot: a method's name, colour and values per group.
pub struct BoxSeries {
    pub name: String,
    pub color: RGBColor,
    /// values[g]: the samples of group g (may be empty: no box is drawn there).
    pub values: Vec<Vec<f64>>,
}

/// The fill colour of the k-th series (a colour-blind-safe categorical palette).
pub fn series_color(k: usize) -> RGBColor {
    const PALETTE: [RGBColor; 7] = [
        RGBColor(0x1F, 0x77, 0xB4),
        RGBColor(0xFF, 0x7F, 0x0E),
        RGBColor(0x2C, 0xA0, 0x2C),
        RGBColor(0x94, 0x67, 0xBD),
        RGBColor(0x8C, 0x56, 0x4B),
        RGBColor(0xD6, 0x27, 0x28),
        RGBColor(0x17, 0xBE, 0xCF),
    ];
    PALETTE[k % PALETTE.len()]
}

/// The chart of every report figure: f64 on both axes, drawn as SVG.
pub type SvgChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws the series' names and swatches in a box at the chart's upper right, as every report
/// figure does.
pub fn draw_series_legend<'a, 'b: 'a>(chart: &mut SvgChart<'a, 'b>) -> Result<(), String> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(|e| e.to_string())
}

/// The SVG text of a grouped box plot: for each group (x axis, labelled `groups`) one box per
/// series side by side, filled with the series' colour, with median line, whiskers and
/// outliers; a legend above the boxes names the series. The y range covers every value and
/// `y_floor` (`box_plot_y_range`); each series' glyphs are `BoxGlyphs`.
pub fn grouped_box_plot_svg(
    title: &str,
    y_label: &str,
    groups: &[String],
    series: &[BoxSeries],
    y_floor: f64,
) -> Result<String, RunError> {
    let err = |e: String| RunError::Figure(format!("plotting `{title}`: {e}"));
    let (y_lo, y_hi) = box_plot_y_range(groups, series, y_floor).map_err(err)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
        let n_groups = groups.len();
        let x_range = -0.5f64..n_groups as f64 - 0.5;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x_range, y_lo..y_hi)
            .map_err(|e| err(e.to_string()))?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_desc(y_label)
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(|e| err(e.to_string()))?;
        let slot = 0.8 / series.len() as f64;
        for (k, s) in series.iter().enumerate() {
            let color = s.color;
            let mut glyphs = BoxGlyphs::default();
            for (g, values) in s.values.iter().enumerate() {
                let Some(b) = BoxStats::new(values) else {
                    continue;
                };
                let centre = g as f64 - 0.4 + slot * (k as f64 + 0.5);
                glyphs.add(&b, centre, slot, color);
            }
            chart
                .draw_series(glyphs.boxes)
                .map_err(|e| err(e.to_string()))?
                .label(s.name.as_str())
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 6), (x + 14, y + 6)], color.mix(0.75).filled())
                });
            chart
                .draw_series(glyphs.lines)
                .map_err(|e| err(e.to_string()))?;
            chart
                .draw_series(glyphs.dots)
                .map_err(|e| err(e.to_string()))?;
        }
        // Group names under the axis, centred on each group.
        let label_style = ("sans-serif", 16)
            .into_font()
            .color(&BLACK)
            .pos(Pos::new(HPos::Center, VPos::Top));
        for (g, name) in groups.iter().enumerate() {
            let (px, py) = chart.backend_coord(&(g as f64, y_lo));
            root.draw(&Text::new(name.clone(), (px, py + 8), label_style.clone()))
                .map_err(|e| err(e.to_string()))?;
        }
        draw_series_legend(&mut chart).map_err(err)?;
        root.present().map_err(|e| err(e.to_string()))?;
    }
    Ok(svg)
}

/// The y range of a grouped box plot, after checking that there are groups and series and
/// that every series has one set of values per group: the values' range and `y_floor`, with
/// 5 % padding (at least 1) below and, above the highest box, room for the legend
/// (0.1 · range per series).
fn box_plot_y_range(
    groups: &[String],
    series: &[BoxSeries],
    y_floor: f64,
) -> Result<(f64, f64), String> {
    if groups.is_empty() || series.is_empty() {
        return Err("no groups or no series to plot".into());
    }
    if let Some(s) = series.iter().find(|s| s.values.len() != groups.len()) {
        return Err(format!(
            "series `{}` has {} groups, expected {}",
            s.name,
            s.values.len(),
            groups.len()
        ));
    }
    let all = series
        .iter()
        .flat_map(|s| s.values.iter().flatten().copied());
    let (lo, hi) = all.fold((y_floor, y_floor), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !(lo.is_finite() && hi.is_finite()) {
        return Err("non-finite values".into());
    }
    let pad = ((hi - lo) * 0.05).max(1.0);
    Ok((
        lo - pad,
        hi + pad + 0.1 * (series.len() as f64) * (hi - lo).max(1.0),
    ))
}

/// The glyphs of one series' boxes, drawn as three series so that the legend shows the box:
/// the filled and outlined boxes, the median, whisker and cap lines, and the outlier dots.
#[derive(Default)]
struct BoxGlyphs {
    boxes: Vec<Rectangle<(f64, f64)>>,
    lines: Vec<PathElement<(f64, f64)>>,
    dots: Vec<Circle<(f64, f64), i32>>,
}

impl BoxGlyphs {
    /// One box at x = `centre`, 0.8 of the series' `slot` wide: q1..q3 filled with `color`
    /// and outlined, the median as a thick line, whiskers from the box to the whisker ends
    /// with caps 0.4 slot wide, and each outlier as a circle.
    fn add(&mut self, b: &BoxStats, centre: f64, slot: f64, color: RGBColor) {
        let (x0, x1) = (centre - 0.4 * slot, centre + 0.4 * slot);
        self.boxes.push(Rectangle::new(
            [(x0, b.q3), (x1, b.q1)],
            color.mix(0.75).filled(),
        ));
        self.boxes.push(Rectangle::new(
            [(x0, b.q3), (x1, b.q1)],
            BLACK.stroke_width(1),
        ));
        self.lines.push(PathElement::new(
            vec![(x0, b.median), (x1, b.median)],
            BLACK.stroke_width(2),
        ));
        self.lines.push(PathElement::new(
            vec![(centre, b.q3), (centre, b.whisker_high)],
            BLACK,
        ));
        self.lines.push(PathElement::new(
            vec![(centre, b.q1), (centre, b.whisker_low)],
            BLACK,
        ));
        for w in [b.whisker_low, b.whisker_high] {
            self.lines.push(PathElement::new(
                vec![(centre - 0.2 * slot, w), (centre + 0.2 * slot, w)],
                BLACK,
            ));
        }
        self.dots.extend(
            b.outliers
                .iter()
                .map(|&v| Circle::new((centre, v), 3, color.stroke_width(1))),
        );
    }
}

/// Writes [`grouped_box_plot_svg`] to `path` atomically.
pub fn write_grouped_box_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    groups: &[String],
    series: &[BoxSeries],
    y_floor: f64,
) -> Result<(), RunError> {
    let svg = grouped_box_plot_svg(title, y_label, groups, series, y_floor)?;
    write_atomic(path, svg.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quartiles_interpolate_and_outliers_leave_the_whiskers() {
        let b = BoxStats::new(&[5.0, 1.0, 3.0, 2.0, 4.0]).unwrap();
        assert_eq!((b.q1, b.median, b.q3), (2.0, 3.0, 4.0));
        assert_eq!((b.whisker_low, b.whisker_high), (1.0, 5.0));
        assert!(b.outliers.is_empty());
        // n = 4: h = 0.75, 1.5, 2.25.
        let b = BoxStats::new(&[1.0, 2.0, 3.0, 4.0]).unwrap();
        assert_eq!((b.q1, b.median, b.q3), (1.75, 2.5, 3.25));
        // 100 is beyond q3 + 1.5 IQR: an outlier; the upper whisker stops at the largest inlier.
        let b = BoxStats::new(&[1.0, 2.0, 3.0, 4.0, 5.0, 100.0]).unwrap();
        assert_eq!(b.outliers, vec![100.0]);
        assert_eq!(b.whisker_high, 5.0);
        assert_eq!(b.whisker_low, 1.0);
        let b = BoxStats::new(&[7.0]).unwrap();
        assert_eq!(
            (b.q1, b.median, b.q3, b.whisker_low, b.whisker_high),
            (7.0, 7.0, 7.0, 7.0, 7.0)
        );
        assert!(BoxStats::new(&[]).is_none());
        assert!(BoxStats::new(&[1.0, f64::NAN]).is_none());
    }

    #[test]
    fn box_plot_draws_one_box_per_series_and_group() {
        let groups: Vec<String> = ["a", "b", "c"].iter().map(|s| s.to_string()).collect();
        let series: Vec<BoxSeries> = (0..2)
            .map(|k| BoxSeries {
                name: format!("m{k}"),
                color: series_color(k),
                values: (0..3)
                    .map(|g| (0..6).map(|n| (k * 10 + g + n) as f64).collect())
                    .collect(),
            })
            .collect();
        let svg = grouped_box_plot_svg("t", "y", &groups, &series, 0.0).unwrap();
        for k in 0..2 {
            let c = series_color(k);
            let fill = format!("fill=\"#{:02X}{:02X}{:02X}\"", c.0, c.1, c.2);
            // three boxes and one legend swatch
            assert_eq!(svg.matches(&fill).count(), 4, "{fill}");
        }
        // plotters writes a text element's content on its own line
        assert!(svg.contains("\nm0\n") && svg.contains("\nm1\n"), "legend");
        assert!(
            ["a", "b", "c"]
                .iter()
                .all(|g| svg.contains(&format!("\n{g}\n"))),
            "axis labels"
        );
        let bad = BoxSeries {
            name: "short".into(),
            color: series_color(0),
            values: vec![vec![1.0]],
        };
        assert!(grouped_box_plot_svg("t", "y", &groups, &[bad], 0.0).is_err());
    }
}
