//! Object-centric demonstrations: how the object's markers moved, nothing about the hand.

use serde::{Deserialize, Serialize};

use crate::error::{check_finite, LfdError, Result};
use crate::layout::StateLayout;

/// The demonstration file format version this build reads and writes.
pub const DEMO_FORMAT_VERSION: u32 = 1;

/// Where a demonstration came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// What produced it: "synthetic" (generated in the simulator scene) or "import".
    pub kind: String,
    /// The source file or generator command.
    pub source: String,
    /// Free-form details: capture rate, noise level, marker mapping, frame, seed.
    #[serde(default)]
    pub details: serde_json::Map<String, serde_json::Value>,
}

/// One demonstration (docs/design.md 3): marker positions and velocities in the task frame
/// at the control rate, and the tracking covariance Σ of x̄ (how closely the robot must follow
/// it; x̄ = [positions of all markers, velocities of all markers]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Demo {
    pub format_version: u32,
    pub task: String,
    /// A short name, unique among a task's demonstrations (e.g. "clockwise").
    pub name: String,
    pub marker_names: Vec<String>,
    /// Samples per second of the trajectory (the control rate).
    pub rate_hz: f64,
    /// positions[t][m] = [x, y, z] of marker m at step t, metres, task frame.
    pub positions: Vec<Vec<[f64; 3]>>,
    /// velocities[t][m], metres per second.
    pub velocities: Vec<Vec<[f64; 3]>>,
    /// Σ, dX̄ x dX̄, row-major as nested rows.
    pub tracking_covariance: Vec<Vec<f64>>,
    pub provenance: Provenance,
}

impl Demo {
    /// T, the number of steps.
    pub fn horizon(&self) -> usize {
        self.positions.len()
    }

    /// dX̄ = 6 × markers.
    pub fn object_dim(&self) -> usize {
        6 * self.marker_names.len()
    }

    /// x̄_t in the layout's order: all marker positions, then all marker velocities.
    pub fn object_state(&self, t: usize) -> Vec<f64> {
        let mut v = Vec::with_capacity(self.object_dim());
        for p in &self.positions[t] {
            v.extend_from_slice(p);
        }
        for p in &self.velocities[t] {
            v.extend_from_slice(p);
        }
        v
    }

    /// Σ flattened row-major.
    pub fn tracking_covariance_flat(&self) -> Vec<f64> {
        self.tracking_covariance.iter().flatten().copied().collect()
    }

    /// Checks the version, the shapes, finiteness, a symmetric positive definite Σ, and — when
    /// a layout is given — that the markers are the layout's markers in its order.
    pub fn validate(&self, layout: Option<&StateLayout>) -> Result<()> {
        if self.format_version != DEMO_FORMAT_VERSION {
            return Err(LfdError::Format(format!(
                "field `format_version`: this build reads version {DEMO_FORMAT_VERSION}, the file has {}",
                self.format_version
            )));
        }
        let m = self.marker_names.len();
        if m == 0 {
            return Err(LfdError::Format("field `marker_names`: no markers".into()));
        }
        if !(self.rate_hz > 0.0 && self.rate_hz.is_finite()) {
            return Err(LfdError::Format(format!(
                "field `rate_hz`: expected a positive number, got {}",
                self.rate_hz
            )));
        }
        if self.positions.is_empty() {
            return Err(LfdError::Format("field `positions`: no samples".into()));
        }
        if self.velocities.len() != self.positions.len() {
            return Err(LfdError::Format(format!(
                "field `velocities`: {} steps, but `positions` has {}",
                self.velocities.len(),
                self.positions.len()
            )));
        }
        for (field, rows) in [
            ("positions", &self.positions),
            ("velocities", &self.velocities),
        ] {
            for (t, row) in rows.iter().enumerate() {
                if row.len() != m {
                    return Err(LfdError::Format(format!(
                        "field `{field}` step {t}: {} markers, expected {m}",
                        row.len()
                    )));
                }
                for p in row {
                    check_finite(field, p).map_err(|_| {
                        LfdError::Format(format!("field `{field}` step {t}: non-finite value"))
                    })?;
                }
            }
        }
        let d = self.object_dim();
        if self.tracking_covariance.len() != d
            || self.tracking_covariance.iter().any(|r| r.len() != d)
        {
            return Err(LfdError::Format(format!(
                "field `tracking_covariance`: expected {d} x {d} (6 per marker)"
            )));
        }
        let flat = self.tracking_covariance_flat();
        check_finite("tracking_covariance", &flat).map_err(|_| {
            LfdError::Format("field `tracking_covariance`: non-finite value".into())
        })?;
        let mut r = vec![0.0; d * d];
        crate::linalg::cholesky_upper(&flat, d, &mut r).map_err(|_| {
            LfdError::Format("field `tracking_covariance`: not symmetric positive definite".into())
        })?;
        if let Some(layout) = layout {
            if layout.marker_names() != self.marker_names.as_slice() {
                return Err(LfdError::Format(format!(
                    "field `marker_names`: {:?}, but task `{}` has markers {:?}",
                    self.marker_names,
                    self.task,
                    layout.marker_names()
                )));
            }
        }
        Ok(())
    }
}
