//! CSV recordings: OptiTrack Motive's marker export and a plain per-marker layout, and the
//! plain-layout writer.
//!
//! **Motive** (format versions 1.2x): row 1 is `key,value` pairs (`Format Version`, `Export
//! Frame Rate` or `Capture Frame Rate`, `Length Units`: `Meters`/`Centimeters`/`Millimeters`),
//! then a blank row, then header rows `Type`, `Name`, `ID`, optionally `Parent` (labelled in
//! column 1 or 2, or unlabelled in that order), the property row (`Rotation`, `Position`, ...)
//! and the column row `Frame,Time (Seconds),X,Y,Z,...`. Every `Position` X, Y, Z column triple
//! becomes a marker named by its `Name` cell (a repeated name gets `#2`, `#3`, ...); rotation and
//! error columns are skipped. A marker is missing in a row where any of its three cells is blank.
//!
//! **Plain**: optional leading comment lines starting with `#`, of which `# units: <unit>` (or
//! `# units = <unit>`) sets the units; then the header `time,<m>_x,<m>_y,<m>_z,...` where the time
//! column is one of `time`, `t`, `time_s`, `time (s)` (seconds) and each marker has three columns
//! `<m>_x`, `<m>_y`, `<m>_z` (or `<m>.x`, ...; the axis letter in any case) in that order. Each data
//! row has a time and, per marker, three numbers or three blank cells (missing). Rows must have
//! exactly the header's number of cells. The rate is (rows - 1) / (last time - first time).
//!
//! In both layouts `NaN` or infinite cells are errors (a missing sample is a blank cell), and
//! time stamps must increase strictly.

use std::fmt::Write as _;

use lfd_core::Demo;
use thiserror::Error;

use crate::recording::{Recording, SourceFormat};

/// Why a text is not a readable CSV recording: the 1-based line and the problem.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("line {line}: {reason}")]
pub struct CsvError {
    pub line: usize,
    pub reason: String,
}

fn err(line: usize, reason: impl Into<String>) -> CsvError {
    CsvError {
        line,
        reason: reason.into(),
    }
}

/// Splits one CSV line into cells; `"..."` quotes a cell, `""` inside quotes is one `"`.
fn split_cells(line: &str) -> Vec<String> {
    let mut cells = Vec::new();
    let mut cell = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cell.push('"');
                chars.next();
            }
            '"' => quoted = !quoted,
            ',' if !quoted => cells.push(std::mem::take(&mut cell)),
            _ => cell.push(c),
        }
    }
    cells.push(cell);
    cells
}

/// Parses a numeric cell: `Ok(None)` for a blank cell, an error for text or a non-finite value.
fn number(cell: &str, line: usize, column: &str) -> Result<Option<f64>, CsvError> {
    let t = cell.trim();
    if t.is_empty() {
        return Ok(None);
    }
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(Some(v)),
        Ok(_) => Err(err(
            line,
            format!(
                "column `{column}`: non-finite value `{t}` (leave the cell blank to mark a \
                 missing sample)"
            ),
        )),
        Err(_) => Err(err(
            line,
            format!("column `{column}`: `{t}` is not a number"),
        )),
    }
}

/// Reads a CSV recording, Motive if the first line starts with `Format Version`, else plain.
pub fn read_csv(text: &str) -> Result<Recording, CsvError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let first = text.lines().next().unwrap_or("");
    if first.trim_start().starts_with("Format Version") {
        read_motive_csv(text)
    } else {
        read_plain_csv(text)
    }
}

fn times_to_rate(times: &[f64], line: usize) -> Result<f64, CsvError> {
    if times.len() < 2 {
        return Err(err(
            line,
            format!(
                "{} data rows: at least 2 are needed to know the frame rate",
                times.len()
            ),
        ));
    }
    let span = times[times.len() - 1] - times[0];
    Ok((times.len() - 1) as f64 / span)
}

fn check_increasing(times: &[f64], lines: &[usize]) -> Result<(), CsvError> {
    for k in 1..times.len() {
        if times[k] <= times[k - 1] {
            return Err(err(
                lines[k],
                format!(
                    "time {} does not increase past the previous row's {}",
                    times[k],
                    times[k - 1]
                ),
            ));
        }
    }
    Ok(())
}

/// The data rows of a recording, in file order: each row's time, 1-based line and samples.
#[derive(Default)]
struct DataRows {
    times: Vec<f64>,
    lines: Vec<usize>,
    samples: Vec<Vec<Option<[f64; 3]>>>,
}

impl DataRows {
    fn push(&mut self, time: f64, line: usize, row: Vec<Option<[f64; 3]>>) {
        self.times.push(time);
        self.lines.push(line);
        self.samples.push(row);
    }
}

/// The plain layout (module docs): the comment lines and header, the marker names from the
/// header, then the data rows.
pub fn read_plain_csv(text: &str) -> Result<Recording, CsvError> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    let (header_line, header, units) = plain_header(&mut lines)?;
    let labels = plain_marker_names(&header, header_line)?;
    let rows = plain_rows(lines, header.len(), &labels)?;
    check_increasing(&rows.times, &rows.lines)?;
    let last_line = rows.lines.last().copied().unwrap_or(header_line);
    let rate = times_to_rate(&rows.times, last_line)?;
    let t0 = rows.times[0];
    let times = rows.times.iter().map(|t| t - t0).collect();
    Recording::new(
        SourceFormat::PlainCsv,
        labels,
        rate,
        0,
        times,
        rows.samples,
        units,
    )
    .map_err(|reason| err(last_line, reason))
}

/// Reads the plain layout up to its header row, skipping blank lines and `#` comments (of
/// which `# units: <unit>` or `# units = <unit>` sets the units): the header's line, its
/// cells and the units ("" unless stated).
fn plain_header<'a>(
    lines: &mut impl Iterator<Item = (usize, &'a str)>,
) -> Result<(usize, Vec<String>, String), CsvError> {
    let mut units = String::new();
    loop {
        match lines.next() {
            None => return Err(err(1, "no header row `time,<m>_x,<m>_y,<m>_z,...`")),
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((_, l)) if l.trim_start().starts_with('#') => {
                let body = l.trim_start().trim_start_matches('#').trim();
                let lower = body.to_ascii_lowercase();
                if let Some(rest) = lower.strip_prefix("units") {
                    let rest = rest.trim_start();
                    if let Some(v) = rest.strip_prefix(':').or_else(|| rest.strip_prefix('=')) {
                        units = v.trim().to_string();
                    }
                }
            }
            Some((n, l)) => return Ok((n, split_cells(l), units)),
        }
    }
}

/// The marker names of a plain header: the first column must be the time, then each marker
/// has `<m>_x`, `<m>_y`, `<m>_z` (or `<m>.x`, ...) in that order, each name once.
fn plain_marker_names(header: &[String], header_line: usize) -> Result<Vec<String>, CsvError> {
    let time_name = header[0].trim().to_ascii_lowercase();
    if !["time", "t", "time_s", "time (s)"].contains(&time_name.as_str()) {
        return Err(err(
            header_line,
            format!(
                "the first column is `{}`, expected `time` (or `t`, `time_s`, `time (s)`) \
                 followed by `<marker>_x,<marker>_y,<marker>_z` columns",
                header[0].trim()
            ),
        ));
    }
    let coords = &header[1..];
    if coords.is_empty() || !coords.len().is_multiple_of(3) {
        return Err(err(
            header_line,
            format!(
                "{} coordinate columns after `time`: expected three (x, y, z) per marker",
                coords.len()
            ),
        ));
    }
    let mut labels: Vec<String> = Vec::new();
    for (k, triple) in coords.chunks(3).enumerate() {
        let name = plain_triple_name(triple, k, header_line)?;
        if labels.contains(&name) {
            return Err(err(header_line, format!("marker `{name}` appears twice")));
        }
        labels.push(name);
    }
    Ok(labels)
}

/// The marker name of the `k`-th (from 0) coordinate triple of a plain header: the common
/// stem of its `<stem>_x`, `<stem>_y`, `<stem>_z` cells (the separator `_` or `.`, the axis
/// letter in any case).
fn plain_triple_name(triple: &[String], k: usize, header_line: usize) -> Result<String, CsvError> {
    let mut name: Option<&str> = None;
    for (cell, axis) in triple.iter().zip(["x", "y", "z"]) {
        let c = cell.trim();
        let split = c
            .len()
            .checked_sub(2)
            .filter(|&i| c.is_char_boundary(i))
            .map(|i| c.split_at(i));
        let ok = match split {
            Some((stem, suffix))
                if !stem.is_empty()
                    && (suffix.eq_ignore_ascii_case(&format!("_{axis}"))
                        || suffix.eq_ignore_ascii_case(&format!(".{axis}"))) =>
            {
                match name {
                    None => {
                        name = Some(stem);
                        true
                    }
                    Some(n) => n == stem,
                }
            }
            _ => false,
        };
        if !ok {
            return Err(err(
                header_line,
                format!(
                    "column {} is `{c}`: expected marker {}'s `<marker>_{axis}`",
                    2 + 3 * k + ["x", "y", "z"].iter().position(|a| *a == axis).unwrap_or(0),
                    k + 1
                ),
            ));
        }
    }
    Ok(name.unwrap_or_default().to_string())
}

/// The data rows after a plain header of `width` cells: blank and `#` lines are skipped;
/// each row has a time and, per marker, three numbers or three blank cells (missing).
fn plain_rows<'a>(
    lines: impl Iterator<Item = (usize, &'a str)>,
    width: usize,
    labels: &[String],
) -> Result<DataRows, CsvError> {
    let mut rows = DataRows::default();
    for (n, l) in lines {
        if l.trim().is_empty() || l.trim_start().starts_with('#') {
            continue;
        }
        let cells = split_cells(l);
        if cells.len() != width {
            return Err(err(
                n,
                format!("{} cells, the header has {}", cells.len(), width),
            ));
        }
        let t = number(&cells[0], n, "time")?.ok_or_else(|| err(n, "the time cell is blank"))?;
        let mut row = Vec::with_capacity(labels.len());
        for (m, label) in labels.iter().enumerate() {
            let mut xyz = [0.0; 3];
            let mut present = 0;
            for (a, axis) in ["x", "y", "z"].iter().enumerate() {
                if let Some(v) = number(&cells[1 + 3 * m + a], n, &format!("{label}_{axis}"))? {
                    xyz[a] = v;
                    present += 1;
                }
            }
            row.push(match present {
                3 => Some(xyz),
                0 => None,
                _ => {
                    return Err(err(
                        n,
                        format!(
                            "marker `{label}` has {present} of 3 coordinates: give all three or \
                             leave all three blank"
                        ),
                    ))
                }
            });
        }
        rows.push(t, n, row);
    }
    Ok(rows)
}

/// The header rows of a Motive export above its column row.
struct MotiveHeader<'a> {
    /// The `Frame,Time (Seconds),X,Y,Z,...` row.
    axes: &'a [String],
    /// The row just above it (`Rotation`, `Position`, ...).
    property: &'a [String],
    /// The `Name` row (labelled, else the second non-blank header row).
    names: &'a [String],
}

/// The Motive layout (module docs): the metadata row, the header rows, the marker columns,
/// the data rows, then the frame rate (stated, else from the times) and first frame.
pub fn read_motive_csv(text: &str) -> Result<Recording, CsvError> {
    let rows: Vec<(usize, Vec<String>)> = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, split_cells(l)))
        .collect();
    let meta = match rows.first() {
        Some((_, cells)) => cells,
        None => return Err(err(1, "empty file")),
    };
    let meta_value = |key: &str| {
        meta.chunks(2)
            .find(|kv| kv[0].trim().eq_ignore_ascii_case(key))
            .and_then(|kv| kv.get(1))
            .map(|v| v.trim().to_string())
    };
    let axis_idx = rows
        .iter()
        .position(|(_, r)| {
            r[0].trim().eq_ignore_ascii_case("frame")
                && r.get(1)
                    .is_some_and(|c| c.trim().to_ascii_lowercase().starts_with("time"))
        })
        .ok_or_else(|| {
            err(
                2,
                "a Motive CSV needs a `Frame,Time (Seconds),X,Y,Z,...` row",
            )
        })?;
    let axis_line = rows[axis_idx].0;
    let header = motive_header(&rows, axis_idx)?;
    let (labels, columns) = motive_position_columns(&header, axis_line)?;
    let (data, first_frame) = motive_rows(&rows[axis_idx + 1..], &labels, &columns)?;
    check_increasing(&data.times, &data.lines)?;
    let last_line = data.lines.last().copied().unwrap_or(axis_line);
    let rate = match meta_value("Export Frame Rate").or_else(|| meta_value("Capture Frame Rate")) {
        Some(v) => match v.parse::<f64>() {
            Ok(r) if r.is_finite() && r > 0.0 => r,
            _ => return Err(err(1, format!("frame rate `{v}` is not a positive number"))),
        },
        None => times_to_rate(&data.times, last_line)?,
    };
    if data.times.is_empty() {
        return Err(err(axis_line, "no data rows after the column row"));
    }
    let first_frame = first_frame.unwrap_or(0.0);
    let first_frame = if first_frame >= 0.0 && first_frame.fract() == 0.0 {
        first_frame as u64
    } else {
        return Err(err(
            data.lines[0],
            format!("frame number {first_frame} is not a whole number >= 0"),
        ));
    };
    let t0 = data.times[0];
    let times = data.times.iter().map(|t| t - t0).collect();
    let units = meta_value("Length Units").unwrap_or_default();
    Recording::new(
        SourceFormat::MotiveCsv,
        labels,
        rate,
        first_frame,
        times,
        data.samples,
        units,
    )
    .map_err(|reason| err(last_line, reason))
}

/// Finds the property and `Name` rows among the non-blank rows between the metadata row and
/// the column row at `axis_idx`; a row is labelled in column 1, or column 2 when 1 is blank.
fn motive_header(
    rows: &[(usize, Vec<String>)],
    axis_idx: usize,
) -> Result<MotiveHeader<'_>, CsvError> {
    let axis_line = rows[axis_idx].0;
    let header_rows: Vec<&Vec<String>> = rows[1..axis_idx]
        .iter()
        .map(|(_, r)| r)
        .filter(|r| r.iter().any(|c| !c.trim().is_empty()))
        .collect();
    let label_of = |r: &Vec<String>| {
        let a = r[0].trim().to_ascii_lowercase();
        if a.is_empty() {
            r.get(1)
                .map(|c| c.trim().to_ascii_lowercase())
                .unwrap_or_default()
        } else {
            a
        }
    };
    let labelled = |name: &str| header_rows.iter().find(|r| label_of(r) == name).copied();
    let property_row = header_rows.last().copied().ok_or_else(|| {
        err(
            axis_line,
            "no Type/Name/ID/Position rows above the column row",
        )
    })?;
    let name_row = labelled("name")
        .or_else(|| (header_rows.len() >= 3).then(|| header_rows[1]))
        .ok_or_else(|| err(axis_line, "no `Name` row above the column row"))?;
    Ok(MotiveHeader {
        axes: &rows[axis_idx].1,
        property: property_row,
        names: name_row,
    })
}

/// The markers of a Motive export and the first column of each: every `Position` X, Y, Z
/// column triple under one name, named by its `Name` cell (`column_N` when blank; a repeated
/// name gets `#2`, `#3`, ...). None is an error.
fn motive_position_columns(
    header: &MotiveHeader,
    axis_line: usize,
) -> Result<(Vec<String>, Vec<usize>), CsvError> {
    let cell = |r: &[String], c: usize| r.get(c).map(|s| s.trim().to_string()).unwrap_or_default();
    let (axes, property_row, name_row) = (header.axes, header.property, header.names);
    let mut labels: Vec<String> = Vec::new();
    let mut columns: Vec<usize> = Vec::new();
    let mut c = 2;
    while c + 2 < axes.len() {
        let is_triple = ["x", "y", "z"]
            .iter()
            .enumerate()
            .all(|(a, axis)| cell(axes, c + a).eq_ignore_ascii_case(axis))
            && (0..3).all(|a| cell(property_row, c + a).eq_ignore_ascii_case("position"))
            && (0..3).all(|a| cell(name_row, c + a) == cell(name_row, c));
        if is_triple {
            let base = cell(name_row, c);
            let base = if base.is_empty() {
                format!("column_{}", c + 1)
            } else {
                base
            };
            let mut name = base.clone();
            let mut k = 2;
            while labels.contains(&name) {
                name = format!("{base}#{k}");
                k += 1;
            }
            labels.push(name);
            columns.push(c);
            c += 3;
        } else {
            c += 1;
        }
    }
    if labels.is_empty() {
        return Err(err(
            axis_line,
            "no Position X,Y,Z column triples: export markers with positions",
        ));
    }
    Ok((labels, columns))
}

/// The data rows of a Motive export (blank rows skipped) and the first row's frame number: a
/// marker is missing in a row where any of its three cells is blank.
fn motive_rows(
    rows: &[(usize, Vec<String>)],
    labels: &[String],
    columns: &[usize],
) -> Result<(DataRows, Option<f64>), CsvError> {
    let mut data = DataRows::default();
    let mut first_frame = None;
    for (n, r) in rows {
        if r.iter().all(|c| c.trim().is_empty()) {
            continue;
        }
        let frame =
            number(&r[0], *n, "Frame")?.ok_or_else(|| err(*n, "the Frame cell is blank"))?;
        first_frame.get_or_insert(frame);
        let t = match r.get(1) {
            Some(c) => number(c, *n, "Time")?,
            None => None,
        }
        .ok_or_else(|| err(*n, "the Time cell is blank"))?;
        let mut row = Vec::with_capacity(labels.len());
        for (label, &col) in labels.iter().zip(columns) {
            let mut xyz = [0.0; 3];
            let mut present = 0;
            for a in 0..3 {
                let v = match r.get(col + a) {
                    Some(c) => number(c, *n, &format!("{label} {}", ["X", "Y", "Z"][a]))?,
                    None => None,
                };
                if let Some(v) = v {
                    xyz[a] = v;
                    present += 1;
                }
            }
            row.push((present == 3).then_some(xyz));
        }
        data.push(t, *n, row);
    }
    Ok((data, first_frame))
}

/// The plain layout of a demonstration's positions: `# units: m`, then
/// `time,<m>_x,<m>_y,<m>_z,...` and one row per step at time step / rate_hz. Numbers are written
/// in Rust's shortest round-trip form, so reading gives back the same f64 values. Marker names
/// must not contain `,`, `"`, `#` or line breaks.
pub fn plain_csv_of_demo(demo: &Demo) -> Result<String, String> {
    for name in &demo.marker_names {
        if name.is_empty() || name.contains([',', '"', '#', '\n', '\r']) {
            return Err(format!(
                "marker name `{name}` cannot be a CSV column name (empty, or has , \" # or a \
                 line break)"
            ));
        }
    }
    let mut out = String::from("# units: m\n");
    let _ = writeln!(out, "# task: {}", demo.task.replace(['\n', '\r'], " "));
    out.push_str("time");
    for name in &demo.marker_names {
        let _ = write!(out, ",{name}_x,{name}_y,{name}_z");
    }
    out.push('\n');
    for (t, row) in demo.positions.iter().enumerate() {
        if row.len() != demo.marker_names.len() {
            return Err(format!(
                "step {t} has {} markers, the demonstration names {}",
                row.len(),
                demo.marker_names.len()
            ));
        }
        let _ = write!(out, "{:?}", t as f64 / demo.rate_hz);
        for p in row {
            let _ = write!(out, ",{:?},{:?},{:?}", p[0], p[1], p[2]);
        }
        out.push('\n');
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoted_cells_split() {
        assert_eq!(
            split_cells(r#"a,"b,c",,"d""e""#),
            vec!["a", "b,c", "", "d\"e"]
        );
    }

    #[test]
    fn plain_reads_units_blanks_and_rate() {
        let text = "# units: mm\ntime,a_x,a_y,a_z,B.X,B.Y,B.Z\n0,1,2,3,4,5,6\n0.5,1,2,3,,,\n1.0,7,8,9,1,1,1\n";
        let r = read_plain_csv(text).unwrap();
        assert_eq!(r.labels(), ["a", "B"]);
        assert_eq!(r.units_label(), "mm");
        assert_eq!(r.rate_hz(), 2.0);
        assert_eq!(r.sample(1, 1), None);
        assert_eq!(r.sample(2, 0), Some([7.0, 8.0, 9.0]));
    }

    #[test]
    fn plain_refuses_nan_partial_and_bad_header() {
        let nan = "time,a_x,a_y,a_z\n0,1,2,3\n1,NaN,2,3\n";
        let e = read_plain_csv(nan).unwrap_err();
        assert_eq!(e.line, 3);
        assert!(e.reason.contains("non-finite"), "{e}");
        let inf = "time,a_x,a_y,a_z\n0,1,2,3\n1,1,inf,3\n";
        assert!(read_plain_csv(inf)
            .unwrap_err()
            .reason
            .contains("non-finite"));
        let partial = "time,a_x,a_y,a_z\n0,1,2,3\n1,1,,3\n";
        assert!(read_plain_csv(partial)
            .unwrap_err()
            .reason
            .contains("2 of 3"));
        let header = "time,a_x,a_z,a_y\n0,1,2,3\n1,1,2,3\n";
        assert_eq!(read_plain_csv(header).unwrap_err().line, 1);
        let back = "time,a_x,a_y,a_z\n0,1,2,3\n0,1,2,3\n";
        assert!(read_plain_csv(back)
            .unwrap_err()
            .reason
            .contains("increase"));
    }

    #[test]
    fn motive_layout_reads_markers_and_units() {
        let text = "Format Version,1.23,Take Name,T,Export Frame Rate,120.000000,Length Units,Millimeters\n\
\n\
,Type,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Marker,Marker,Marker\n\
,Name,RB,RB,RB,RB,RB,RB,RB,Hand:Thumb,Hand:Thumb,Hand:Thumb\n\
,ID,1,1,1,1,1,1,1,2,2,2\n\
,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Position,Position,Position\n\
Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,X,Y,Z\n\
0,0.000000,0,0,0,1,10,20,30,1,2,3\n\
1,0.008333,0,0,0,1,10,20,30,,,\n\
2,0.016667,0,0,0,1,10,20,30,4,5,6\n";
        let r = read_motive_csv(text).unwrap();
        assert_eq!(r.labels(), ["RB", "Hand:Thumb"]);
        assert_eq!(r.rate_hz(), 120.0);
        assert_eq!(r.units_label(), "Millimeters");
        assert_eq!(r.sample(0, 0), Some([10.0, 20.0, 30.0]));
        assert_eq!(r.sample(1, 1), None);
        assert_eq!(r.sample(2, 1), Some([4.0, 5.0, 6.0]));
        assert_eq!(r.labels_without_prefix(), ["RB", "Thumb"]);
    }
}
