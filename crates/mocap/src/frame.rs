//! The change from the recording's frame (after conversion to metres) to the task frame.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// 3 × 3 rotation, row-major: `rotation[i][j]`.
pub type Rotation = [[f64; 3]; 3];

const IDENTITY: Rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// How recording coordinates p (metres) become task coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameSpec {
    /// The recording's frame is the task frame: p_task = p.
    Identity,
    /// A rigid transform given by the user: p_task = R p + t.
    Rigid {
        rotation: Rotation,
        translation: [f64; 3],
    },
    /// Estimated from the first frame of the imported window: with c the centroid of the mapped
    /// markers in that frame, p_task = R (p - c) + origin, so the markers' first-frame centroid
    /// lands at `origin` and the axes are turned by R (identity if the recording's axes are the
    /// task's).
    FirstFrameCentroid {
        rotation: Rotation,
        origin: [f64; 3],
    },
}

impl FrameSpec {
    /// Checks that the rotation is proper: RᵀR = I and det R = 1 within 1e-6, all finite.
    pub fn check(&self) -> Result<(), String> {
        let (r, v) = match self {
            FrameSpec::Identity => return Ok(()),
            FrameSpec::Rigid {
                rotation,
                translation,
            } => (rotation, translation),
            FrameSpec::FirstFrameCentroid { rotation, origin } => (rotation, origin),
        };
        if r.iter().flatten().chain(v).any(|x| !x.is_finite()) {
            return Err("the frame has a non-finite number".into());
        }
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| r[k][i] * r[k][j]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                if (dot - want).abs() > 1e-6 {
                    return Err(format!(
                        "the rotation {r:?} is not orthonormal (column {i} · column {j} = {dot})"
                    ));
                }
            }
        }
        let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
            - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        if (det - 1.0).abs() > 1e-6 {
            return Err(format!("the rotation has determinant {det}, expected 1"));
        }
        Ok(())
    }

    /// The rigid map (R, t) with p_task = R p + t, given the mapped markers' first-frame
    /// positions (used by [`FrameSpec::FirstFrameCentroid`]: t = origin - R c).
    pub fn resolve(&self, first_frame: &[[f64; 3]]) -> (Rotation, [f64; 3]) {
        match self {
            FrameSpec::Identity => (IDENTITY, [0.0; 3]),
            FrameSpec::Rigid {
                rotation,
                translation,
            } => (*rotation, *translation),
            FrameSpec::FirstFrameCentroid { rotation, origin } => {
                let n = first_frame.len().max(1) as f64;
                let mut c = [0.0; 3];
                for p in first_frame {
                    for a in 0..3 {
                        c[a] += p[a] / n;
                    }
                }
                let rc = apply(rotation, &[0.0; 3], c);
                (
                    *rotation,
                    [origin[0] - rc[0], origin[1] - rc[1], origin[2] - rc[2]],
                )
            }
        }
    }
}

/// p ↦ R p + t.
pub fn apply(rotation: &Rotation, translation: &[f64; 3], p: [f64; 3]) -> [f64; 3] {
    let mut out = *translation;
    for (i, o) in out.iter_mut().enumerate() {
        *o += (0..3).map(|j| rotation[i][j] * p[j]).sum::<f64>();
    }
    out
}

fn numbers(text: &str, count: usize, what: &str) -> Result<Vec<f64>, String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .map_err(|_| format!("`{}` in the {what} is not a number", s.trim()))
        })
        .collect::<Result<_, _>>()?;
    if v.len() != count {
        return Err(format!("the {what} needs {count} numbers, got {}", v.len()));
    }
    Ok(v)
}

fn rotation_of(v: &[f64]) -> Rotation {
    [[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]]
}

/// The `--frame` grammar:
/// - `identity`
/// - `rigid:r11,r12,r13,r21,r22,r23,r31,r32,r33,tx,ty,tz` (R row-major, t in metres)
/// - `centroid` (origin 0, identity axes), `centroid:ox,oy,oz`, or
///   `centroid:ox,oy,oz:r11,...,r33`
impl FromStr for FrameSpec {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut parts = s.trim().splitn(3, ':');
        let kind = parts.next().unwrap_or("").trim().to_ascii_lowercase();
        let spec = match kind.as_str() {
            "identity" if parts.next().is_none() => FrameSpec::Identity,
            "rigid" => {
                let rest = [parts.next(), parts.next()]
                    .iter()
                    .flatten()
                    .copied()
                    .collect::<Vec<_>>()
                    .join(":");
                let v = numbers(&rest, 12, "rigid frame (9 rotation + 3 translation)")?;
                FrameSpec::Rigid {
                    rotation: rotation_of(&v[..9]),
                    translation: [v[9], v[10], v[11]],
                }
            }
            "centroid" => {
                let origin = match parts.next() {
                    Some(o) => {
                        let v = numbers(o, 3, "centroid origin")?;
                        [v[0], v[1], v[2]]
                    }
                    None => [0.0; 3],
                };
                let rotation = match parts.next() {
                    Some(r) => rotation_of(&numbers(r, 9, "centroid rotation")?),
                    None => IDENTITY,
                };
                FrameSpec::FirstFrameCentroid { rotation, origin }
            }
            _ => {
                return Err(format!(
                    "unknown frame `{s}`: expected `identity`, `rigid:r11,...,r33,tx,ty,tz` or \
                     `centroid[:ox,oy,oz[:r11,...,r33]]`"
                ))
            }
        };
        spec.check()?;
        Ok(spec)
    }
}

impl fmt::Display for FrameSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let flat = |r: &Rotation| {
            r.iter()
                .flatten()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(",")
        };
        match self {
            FrameSpec::Identity => write!(f, "identity"),
            FrameSpec::Rigid {
                rotation,
                translation: t,
            } => write!(f, "rigid:{},{},{},{}", flat(rotation), t[0], t[1], t[2]),
            FrameSpec::FirstFrameCentroid {
                rotation,
                origin: o,
            } => {
                write!(f, "centroid:{},{},{}:{}", o[0], o[1], o[2], flat(rotation))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_checks_frames() {
        assert_eq!("identity".parse::<FrameSpec>(), Ok(FrameSpec::Identity));
        let rigid: FrameSpec = "rigid:0,-1,0,1,0,0,0,0,1,0.1,0,0".parse().unwrap();
        let (r, t) = rigid.resolve(&[]);
        assert_eq!(apply(&r, &t, [1.0, 0.0, 0.0]), [0.1, 1.0, 0.0]);
        assert!("rigid:2,0,0,0,1,0,0,0,1,0,0,0"
            .parse::<FrameSpec>()
            .is_err());
        assert!("rigid:-1,0,0,0,1,0,0,0,1,0,0,0"
            .parse::<FrameSpec>()
            .is_err());
        let c: FrameSpec = "centroid:1,2,3".parse().unwrap();
        let (r, t) = c.resolve(&[[0.0, 0.0, 0.0], [2.0, 2.0, 2.0]]);
        assert_eq!(apply(&r, &t, [1.0, 1.0, 1.0]), [1.0, 2.0, 3.0]);
        let back: FrameSpec = c.to_string().parse().unwrap();
        assert_eq!(back, c);
        assert!("sideways".parse::<FrameSpec>().is_err());
    }
}
