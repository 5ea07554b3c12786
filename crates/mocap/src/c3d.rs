//! A C3D reader that cannot panic: every offset is checked and out-of-range data is an error.
//!
//! What it reads (C3D User Guide, c3d.org):
//! - header (512-byte block 1): parameter block, points, analog values per frame, first and
//!   last frame, scale, data start block, frame rate;
//! - parameter section: groups and parameters, of which it uses `POINT:USED`, `POINT:SCALE`,
//!   `POINT:RATE`, `POINT:DATA_START`, `POINT:FRAMES`, `POINT:UNITS`, `POINT:LABELS` (and
//!   `LABELS2`, `LABELS3`, ... appended, then cut to `POINT:USED`), `ANALOG:USED`,
//!   `ANALOG:RATE`, `TRIAL:ACTUAL_START_FIELD` and `TRIAL:ACTUAL_END_FIELD`;
//! - processor types Intel (84, little-endian IEEE), DEC (85, little-endian integers, VAX F
//!   floats) and MIPS/SGI (86, big-endian IEEE);
//! - integer data (`POINT:SCALE` > 0: coordinate = int16 × scale) and float data (scale < 0).
//!
//! A sample is missing if its 4th (residual) word is negative (as int16 in integer files, so
//! 0x8000 = -32768 is invalid; as a float in float files) or any coordinate is not finite.

use std::collections::HashMap;

use thiserror::Error;

use crate::c3d_frames::FrameSources;
use crate::recording::{Recording, SourceFormat};

/// Why a byte string is not a readable C3D file.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum C3dError {
    #[error("not a C3D file: {0}")]
    NotC3d(String),
    #[error(
        "{what} at bytes {start}..{end} lies past the end of the {file_len}-byte file (truncated?)"
    )]
    OutOfRange {
        what: String,
        start: u64,
        end: u64,
        file_len: usize,
    },
    #[error("{0}")]
    Invalid(String),
}

/// The processor type of the parameter section: the byte order and float format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Processor {
    /// Little-endian, IEEE floats.
    Intel,
    /// Little-endian integers, VAX F floats.
    Dec,
    /// Big-endian, IEEE floats (MIPS / SGI).
    Mips,
}

const BLOCK: usize = 512;
const C3D_KEY: u8 = 0x50;

/// Whether the bytes start like a C3D file: the key 0x50 in byte 2 and a known processor byte
/// at the start of the parameter section.
pub fn looks_like_c3d(bytes: &[u8]) -> bool {
    if bytes.len() < BLOCK || bytes[1] != C3D_KEY || bytes[0] == 0 {
        return false;
    }
    let proc_at = (bytes[0] as usize - 1) * BLOCK + 3;
    matches!(bytes.get(proc_at), Some(84..=86))
}

/// Checked little/big-endian and VAX reads over the file's bytes.
struct Reader<'a> {
    bytes: &'a [u8],
    processor: Processor,
}

impl<'a> Reader<'a> {
    fn slice(&self, start: usize, len: usize, what: &str) -> Result<&'a [u8], C3dError> {
        let end = start.checked_add(len);
        match end {
            Some(end) if end <= self.bytes.len() => Ok(&self.bytes[start..end]),
            _ => Err(C3dError::OutOfRange {
                what: what.to_string(),
                start: start as u64,
                end: start as u64 + len as u64,
                file_len: self.bytes.len(),
            }),
        }
    }

    fn u8_at(&self, at: usize, what: &str) -> Result<u8, C3dError> {
        Ok(self.slice(at, 1, what)?[0])
    }

    fn u16_at(&self, at: usize, what: &str) -> Result<u16, C3dError> {
        let b = self.slice(at, 2, what)?;
        Ok(self.u16_of([b[0], b[1]]))
    }

    fn u16_of(&self, b: [u8; 2]) -> u16 {
        match self.processor {
            Processor::Mips => u16::from_be_bytes(b),
            Processor::Intel | Processor::Dec => u16::from_le_bytes(b),
        }
    }

    fn f32_at(&self, at: usize, what: &str) -> Result<f64, C3dError> {
        let b = self.slice(at, 4, what)?;
        Ok(self.f32_of([b[0], b[1], b[2], b[3]]))
    }

    fn f32_of(&self, b: [u8; 4]) -> f64 {
        match self.processor {
            Processor::Intel => f32::from_le_bytes(b) as f64,
            Processor::Mips => f32::from_be_bytes(b) as f64,
            Processor::Dec => vax_f_to_f64(b),
        }
    }
}

/// Decodes a VAX F float stored as two little-endian 16-bit words, the first holding the sign
/// (bit 15), the 8-bit exponent e (bits 14-7) and the high 7 fraction bits, the second the low 16
/// fraction bits f: value = (-1)^sign × (0.5 + f / 2^24) × 2^(e - 128); e = 0 is zero (with the
/// sign set it is VAX's reserved operand, which IEEE-to-VAX converters write for -0.0: read as
/// zero).
pub fn vax_f_to_f64(b: [u8; 4]) -> f64 {
    let hi = u16::from_le_bytes([b[0], b[1]]) as u32;
    let lo = u16::from_le_bytes([b[2], b[3]]) as u32;
    let sign = hi >> 15;
    let exponent = ((hi >> 7) & 0xff) as i32;
    let fraction = ((hi & 0x7f) << 16) | lo;
    if exponent == 0 {
        return 0.0;
    }
    let mantissa = 0.5 + fraction as f64 / (1u64 << 24) as f64;
    let v = mantissa * 2f64.powi(exponent - 128);
    if sign == 1 {
        -v
    } else {
        v
    }
}

/// One parameter's type, dimensions and raw data.
#[derive(Debug, Clone)]
struct Parameter {
    /// -1 char, 1 byte, 2 int16, 4 float.
    data_type: i8,
    dims: Vec<usize>,
    data: Vec<u8>,
}

/// The parameter section: (GROUP, NAME) in upper case → parameter.
struct Parameters {
    map: HashMap<(String, String), Parameter>,
}

impl Parameters {
    fn get(&self, group: &str, name: &str) -> Option<&Parameter> {
        self.map.get(&(group.to_string(), name.to_string()))
    }

    /// Numeric values: int16 and bytes as integers, floats as read.
    fn numbers(&self, r: &Reader, group: &str, name: &str) -> Option<Vec<f64>> {
        let p = self.get(group, name)?;
        match p.data_type {
            1 => Some(p.data.iter().map(|&b| b as f64).collect()),
            2 => Some(
                p.data
                    .chunks_exact(2)
                    .map(|c| r.u16_of([c[0], c[1]]) as i16 as f64)
                    .collect(),
            ),
            4 => Some(
                p.data
                    .chunks_exact(4)
                    .map(|c| r.f32_of([c[0], c[1], c[2], c[3]]))
                    .collect(),
            ),
            _ => None,
        }
    }

    /// Unsigned 16-bit values (int16 parameters read as u16, floats rounded).
    fn unsigned(&self, r: &Reader, group: &str, name: &str) -> Option<Vec<u64>> {
        let p = self.get(group, name)?;
        match p.data_type {
            2 => Some(
                p.data
                    .chunks_exact(2)
                    .map(|c| r.u16_of([c[0], c[1]]) as u64)
                    .collect(),
            ),
            _ => self.numbers(r, group, name).map(|v| {
                v.into_iter()
                    .map(|x| {
                        if x.is_finite() && x > 0.0 {
                            x.round() as u64
                        } else {
                            0
                        }
                    })
                    .collect()
            }),
        }
    }

    fn first_number(&self, r: &Reader, group: &str, name: &str) -> Option<f64> {
        self.numbers(r, group, name)?.first().copied()
    }

    /// Character parameters as strings: dimension 0 is the string length, the rest count them.
    fn strings(&self, group: &str, name: &str) -> Option<Vec<String>> {
        let p = self.get(group, name)?;
        if p.data_type != -1 {
            return None;
        }
        let len = p.dims.first().copied().unwrap_or(p.data.len()).max(1);
        Some(
            p.data
                .chunks(len)
                .map(|c| {
                    String::from_utf8_lossy(c)
                        .trim_matches(|ch: char| ch == '\0' || ch.is_whitespace())
                        .to_string()
                })
                .collect(),
        )
    }
}

/// Parses the parameter records from `start` until a record with a zero name length or a zero
/// offset to the next one, and at the latest at `data_start` (the data section) if that lies
/// after the parameters, else at the section's declared end.
fn parse_parameters(r: &Reader, start: usize, data_start: usize) -> Result<Parameters, C3dError> {
    let blocks = r.u8_at(start + 2, "parameter section header")? as usize;
    // Some writers declare too few parameter blocks, so the data section bounds the records
    // when it follows them.
    let declared_end = start + blocks.max(1) * BLOCK;
    let end = if data_start > start {
        data_start.max(declared_end)
    } else {
        declared_end
    }
    .min(r.bytes.len());
    let mut groups: HashMap<u8, String> = HashMap::new();
    let mut raw: Vec<(u8, String, Parameter)> = Vec::new();
    let mut pos = start + 4;
    while pos + 2 <= end {
        let name_len = (r.u8_at(pos, "parameter name length")? as i8).unsigned_abs() as usize;
        if name_len == 0 {
            break;
        }
        let id = r.u8_at(pos + 1, "parameter group id")? as i8;
        let name_bytes = r.slice(pos + 2, name_len, "parameter name")?;
        let name = String::from_utf8_lossy(name_bytes)
            .trim()
            .to_ascii_uppercase();
        let offset_at = pos + 2 + name_len;
        let next = r.u16_at(offset_at, "parameter offset")? as usize;
        let body = offset_at + 2;
        if id < 0 {
            groups.insert(id.unsigned_abs(), name);
        } else if id > 0 {
            let parameter = parse_parameter(r, body, &name)?;
            raw.push((id as u8, name, parameter));
        }
        if next == 0 {
            break;
        }
        pos = offset_at + next;
    }
    let mut map = HashMap::new();
    for (gid, name, p) in raw {
        if let Some(g) = groups.get(&gid) {
            map.insert((g.clone(), name), p);
        }
    }
    Ok(Parameters { map })
}

/// One parameter's body at `body`: its data type (-1 char, 1 byte, 2 int16, 4 float), its
/// dimension count and dimensions, then element size × the product of the dimensions bytes of
/// data.
fn parse_parameter(r: &Reader, body: usize, name: &str) -> Result<Parameter, C3dError> {
    let what = format!("parameter {name}");
    let data_type = r.u8_at(body, &what)? as i8;
    let ndims = r.u8_at(body + 1, &what)? as usize;
    let dims: Vec<usize> = r
        .slice(body + 2, ndims, &what)?
        .iter()
        .map(|&d| d as usize)
        .collect();
    let elem = match data_type {
        -1 | 1 => 1,
        2 => 2,
        4 => 4,
        other => {
            return Err(C3dError::Invalid(format!(
                "parameter {name} has data type {other} (expected -1, 1, 2 or 4)"
            )))
        }
    };
    let bytes = dims
        .iter()
        .try_fold(elem, |acc: usize, &d| acc.checked_mul(d))
        .ok_or_else(|| {
            C3dError::Invalid(format!(
                "parameter {name} has dimensions {dims:?} too large"
            ))
        })?;
    let data = r
        .slice(
            body + 2 + ndims,
            bytes,
            &format!("data of parameter {name}"),
        )?
        .to_vec();
    Ok(Parameter {
        data_type,
        dims,
        data,
    })
}

/// The numbers of the 512-byte header (block 1) that the parameters may override.
struct Header {
    points: usize,
    analog_per_frame: usize,
    first_frame: u64,
    last_frame: u64,
    scale: f64,
    data_start_block: usize,
    rate_hz: f64,
}

impl Header {
    /// Reads the header words: points (word 2), analog values per frame (3), first and last
    /// frame (4, 5), scale (float at byte 12), data start block (word 9), rate (float at 20).
    fn read(r: &Reader) -> Result<Header, C3dError> {
        Ok(Header {
            points: r.u16_at(2, "header")? as usize,
            analog_per_frame: r.u16_at(4, "header")? as usize,
            first_frame: r.u16_at(6, "header")? as u64,
            last_frame: r.u16_at(8, "header")? as u64,
            scale: r.f32_at(12, "header")?,
            data_start_block: r.u16_at(16, "header")? as usize,
            rate_hz: r.f32_at(20, "header")?,
        })
    }
}

/// How the point data is stored: the parameters' values, else the header's.
struct PointData {
    /// `POINT:USED`.
    points: usize,
    /// `POINT:SCALE`: coordinate = int16 × scale if positive; negative means float data.
    scale: f64,
    /// `POINT:RATE`, frames per second.
    rate_hz: f64,
    /// `POINT:DATA_START`, the 512-byte block (from 1) where the data section starts.
    data_start_block: usize,
}

impl PointData {
    fn float_data(&self) -> bool {
        self.scale < 0.0
    }

    /// Bytes per stored number: 4 for float data, 2 for int16.
    fn word(&self) -> usize {
        if self.float_data() {
            4
        } else {
            2
        }
    }
}

/// Reads a whole C3D file from its bytes, in stages: the parameter section's place and
/// processor type, the header, the parameters, how points are stored, the frame range, the
/// analog values per frame, labels and units, then the data section.
pub fn read_c3d(bytes: &[u8]) -> Result<Recording, C3dError> {
    let (r, param_start) = parameter_reader(bytes)?;
    let header = Header::read(&r)?;
    let params = parse_parameters(
        &r,
        param_start,
        header.data_start_block.saturating_sub(1) * BLOCK,
    )?;
    let point = point_data(&r, &params, &header)?;
    let resolved = frame_sources(&r, &params, &header).resolve();
    let first_frame = resolved.first_frame;
    let analog_per_frame = analog_per_frame(&r, &params, point.rate_hz, header.analog_per_frame);
    let labels = point_labels(&params, point.points);
    let units = params
        .strings("POINT", "UNITS")
        .and_then(|v| v.into_iter().next())
        .unwrap_or_default();

    let points = point.points;
    // The frame count stated before the data section is measured (the error names it).
    let stated_frames = resolved.frames;
    let too_large = || {
        C3dError::Invalid(format!(
            "{stated_frames} frames of {points} points and {analog_per_frame} analog values do \
             not fit in memory"
        ))
    };
    let frame_bytes = (4 * points)
        .checked_add(analog_per_frame)
        .and_then(|v| v.checked_mul(point.word()))
        .ok_or_else(too_large)?;
    let data_offset = (point.data_start_block - 1) * BLOCK;
    // The data section's length is the last check: fewer whole frames than stated are read
    // (with a warning), a partial last frame means the file was cut off (the slice below fails).
    let resolved = resolved
        .clone()
        .fit_to_data(frame_bytes, bytes.len().saturating_sub(data_offset))
        .unwrap_or(resolved);
    let frames = resolved.frames;
    let total = frame_bytes.checked_mul(frames).ok_or_else(too_large)?;
    let data = r.slice(
        data_offset,
        total,
        &format!("the data section ({frames} frames of {points} points and {analog_per_frame} analog values)"),
    )?;
    let samples = read_samples(&r, &point, data, frames, frame_bytes);
    let times = (0..frames).map(|f| f as f64 / point.rate_hz).collect();
    Recording::new(
        SourceFormat::C3d,
        labels,
        point.rate_hz,
        first_frame,
        times,
        samples,
        units,
    )
    .map(|rec| rec.with_warnings(resolved.warnings))
    .map_err(C3dError::Invalid)
}

/// Checks the header's key (0x50 in byte 2) and parameter section pointer (byte 1, a block
/// number from 1), and returns a reader set to the processor type in the section's 4th byte
/// (84 Intel, 85 DEC, 86 MIPS), with the section's byte offset.
fn parameter_reader(bytes: &[u8]) -> Result<(Reader<'_>, usize), C3dError> {
    if bytes.len() < BLOCK {
        return Err(C3dError::NotC3d(format!(
            "the file is {} bytes, shorter than the 512-byte C3D header",
            bytes.len()
        )));
    }
    if bytes[1] != C3D_KEY {
        return Err(C3dError::NotC3d(format!(
            "byte 2 is 0x{:02x}, not the C3D key 0x50",
            bytes[1]
        )));
    }
    let param_block = bytes[0] as usize;
    if param_block == 0 {
        return Err(C3dError::NotC3d(
            "the header's parameter section pointer is block 0".into(),
        ));
    }
    let param_start = (param_block - 1) * BLOCK;
    let mut r = Reader {
        bytes,
        processor: Processor::Intel,
    };
    r.processor = match r.u8_at(param_start + 3, "parameter section processor byte")? {
        84 => Processor::Intel,
        85 => Processor::Dec,
        86 => Processor::Mips,
        other => {
            return Err(C3dError::NotC3d(format!(
                "processor type {other} in the parameter section (expected 84 Intel, 85 DEC or \
                 86 MIPS)"
            )))
        }
    };
    Ok((r, param_start))
}

/// The point count, scale, rate and data start: each from its `POINT` parameter, else the
/// header. A zero or non-finite scale, a rate that is not positive, or a data section at block
/// 0 is an error.
fn point_data(r: &Reader, params: &Parameters, header: &Header) -> Result<PointData, C3dError> {
    let points = params
        .unsigned(r, "POINT", "USED")
        .and_then(|v| v.first().copied())
        .map_or(header.points, |v| v as usize);
    let scale = params
        .first_number(r, "POINT", "SCALE")
        .unwrap_or(header.scale);
    if !scale.is_finite() || scale == 0.0 {
        return Err(C3dError::Invalid(format!(
            "POINT:SCALE is {scale}: expected a non-zero number (negative = float data)"
        )));
    }
    let rate_hz = params
        .first_number(r, "POINT", "RATE")
        .filter(|v| v.is_finite() && *v > 0.0)
        .unwrap_or(header.rate_hz);
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return Err(C3dError::Invalid(format!(
            "the frame rate (POINT:RATE / header) is {rate_hz}: expected a positive number"
        )));
    }
    let data_start_block = params
        .unsigned(r, "POINT", "DATA_START")
        .and_then(|v| v.first().copied())
        .filter(|&v| v > 0)
        .map_or(header.data_start_block, |v| v as usize);
    if data_start_block == 0 {
        return Err(C3dError::Invalid(
            "the data section starts at block 0".into(),
        ));
    }
    Ok(PointData {
        points,
        scale,
        rate_hz,
        data_start_block,
    })
}

/// The frame range's sources: POINT:FRAMES over the header's range, as ezc3d resolves them,
/// with the TRIAL fields (low word + high word × 2^16) for recordings past 65535 frames (see
/// `c3d_frames`); the data section's length is checked later.
fn frame_sources(r: &Reader, params: &Parameters, header: &Header) -> FrameSources {
    let field = |name: &str| {
        params
            .unsigned(r, "TRIAL", name)
            .filter(|v| v.len() >= 2)
            .map(|v| v[0] + (v[1] << 16))
    };
    FrameSources {
        header_first: header.first_frame,
        header_last: header.last_frame,
        point_frames: params
            .unsigned(r, "POINT", "FRAMES")
            .and_then(|v| v.first().copied()),
        trial: field("ACTUAL_START_FIELD").zip(field("ACTUAL_END_FIELD")),
    }
}

/// Analog values per frame: ANALOG:USED × round(ANALOG:RATE / POINT:RATE), else the header
/// word.
fn analog_per_frame(r: &Reader, params: &Parameters, rate_hz: f64, header_analog: usize) -> usize {
    match (
        params.first_number(r, "ANALOG", "USED"),
        params.first_number(r, "ANALOG", "RATE"),
    ) {
        (Some(used), Some(arate)) if used.is_finite() && arate.is_finite() && arate > 0.0 => {
            let used = (used.max(0.0) as usize) & 0xffff;
            // Saturating float-to-int cast; an absurd ratio fails the size checks later.
            let per = (arate / rate_hz).round().max(0.0) as u32 as usize;
            used * per
        }
        _ => header_analog,
    }
}

/// The point labels: `POINT:LABELS`, then `LABELS2`, `LABELS3`, ... appended, cut to `points`
/// and padded with `point_N` names.
fn point_labels(params: &Parameters, points: usize) -> Vec<String> {
    let mut labels: Vec<String> = params.strings("POINT", "LABELS").unwrap_or_default();
    for k in 2.. {
        match params.strings("POINT", &format!("LABELS{k}")) {
            Some(more) => labels.extend(more),
            None => break,
        }
    }
    labels.truncate(points);
    for i in labels.len()..points {
        labels.push(format!("point_{}", i + 1));
    }
    labels
}

/// The samples `[frame][point]` of the data section: x, y, z and a residual word per point
/// (int16 × scale, or floats); a negative residual or a non-finite coordinate is missing.
/// The analog values after each frame's points are skipped.
fn read_samples(
    r: &Reader,
    point: &PointData,
    data: &[u8],
    frames: usize,
    frame_bytes: usize,
) -> Vec<Vec<Option<[f64; 3]>>> {
    let (points, word, scale) = (point.points, point.word(), point.scale);
    let mut samples = Vec::with_capacity(frames);
    for f in 0..frames {
        let frame = &data[f * frame_bytes..f * frame_bytes + 4 * points * word];
        let mut row = Vec::with_capacity(points);
        for p in 0..points {
            let at = p * 4 * word;
            let (xyz, residual) = if point.float_data() {
                let v = |k: usize| {
                    let b = &frame[at + 4 * k..at + 4 * k + 4];
                    r.f32_of([b[0], b[1], b[2], b[3]])
                };
                ([v(0), v(1), v(2)], v(3))
            } else {
                let v = |k: usize| {
                    let b = &frame[at + 2 * k..at + 2 * k + 2];
                    r.u16_of([b[0], b[1]]) as i16 as f64
                };
                ([v(0) * scale, v(1) * scale, v(2) * scale], v(3))
            };
            let missing = residual < 0.0 || xyz.iter().any(|c| !c.is_finite());
            row.push(if missing { None } else { Some(xyz) });
        }
        samples.push(row);
    }
    samples
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vax_floats_decode() {
        // VAX F 1.0 is the word 0x4080 then 0x0000.
        assert_eq!(vax_f_to_f64([0x80, 0x40, 0, 0]), 1.0);
        assert_eq!(vax_f_to_f64([0x80, 0xc0, 0, 0]), -1.0);
        // 160.0 = 0.625 × 2^8: exponent 136, fraction 0.125 × 2^24 -> high bits 0x20.
        assert_eq!(vax_f_to_f64([0x20, 0x44, 0, 0]), 160.0);
        assert_eq!(vax_f_to_f64([0, 0, 0, 0]), 0.0);
        assert_eq!(vax_f_to_f64([0, 0x80, 0, 0]), 0.0);
    }

    #[test]
    fn short_and_keyless_inputs_are_errors() {
        assert!(matches!(read_c3d(&[]), Err(C3dError::NotC3d(_))));
        let mut png = vec![0u8; 600];
        png[..8].copy_from_slice(&[0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a]);
        assert!(read_c3d(&png).is_err());
        assert!(!looks_like_c3d(&png));
    }
}
