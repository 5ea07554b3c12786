//! Loading reference cases and comparing arrays norm-wise.

use serde_json::Value;
use std::path::Path;

/// The reference README's tolerance for exact passes (forward, backward with its debug
/// values and etas, KL, the BADMM and MDGPS cost terms, the Laplace estimates).
pub const RTOL_EXACT_PASS: f64 = 1e-8;
/// The reference README's tolerance for the dual gradient descent (the η search).
pub const RTOL_DGD: f64 = 1e-6;

/// A check of one case kind; returns a message naming the key and worst element on failure.
pub type Check = fn(&Case) -> Result<(), String>;

/// One reference file.
pub struct Case {
    pub name: String,
    pub kind: String,
    pub config: Value,
    pub inputs: Value,
    pub outputs: Value,
}

impl Case {
    pub fn load(path: &Path) -> Result<Case, String> {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(path).map_err(|e| format!("{name}: {e}"))?;
        let v: Value = serde_json::from_str(&text).map_err(|e| format!("{name}: {e}"))?;
        let kind = v["config"]["kind"]
            .as_str()
            .ok_or_else(|| format!("{name}: no config.kind"))?
            .to_string();
        Ok(Case {
            name,
            kind,
            config: v["config"].clone(),
            inputs: v["inputs"].clone(),
            outputs: v["outputs"].clone(),
        })
    }

    /// inputs[key] flattened, with its shape.
    pub fn input(&self, key: &str) -> Result<Array, String> {
        Array::from_value(&self.inputs[key]).map_err(|e| format!("inputs.{key}: {e}"))
    }

    /// outputs[key] flattened, with its shape.
    pub fn output(&self, key: &str) -> Result<Array, String> {
        Array::from_value(&self.outputs[key]).map_err(|e| format!("outputs.{key}: {e}"))
    }

    /// A scalar input.
    pub fn input_f64(&self, key: &str) -> Result<f64, String> {
        self.inputs[key]
            .as_f64()
            .ok_or_else(|| format!("inputs.{key}: not a number"))
    }

    /// A scalar output.
    pub fn output_f64(&self, key: &str) -> Result<f64, String> {
        self.outputs[key]
            .as_f64()
            .ok_or_else(|| format!("outputs.{key}: not a number"))
    }
}

/// A nested JSON array of numbers, flattened row-major.
#[derive(Debug, Clone)]
pub struct Array {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

impl Array {
    pub fn from_value(v: &Value) -> Result<Array, String> {
        let mut shape = Vec::new();
        let mut cur = v;
        while let Value::Array(items) = cur {
            shape.push(items.len());
            match items.first() {
                Some(first) => cur = first,
                None => break,
            }
        }
        let mut data = Vec::new();
        flatten(v, &mut data)?;
        let expected: usize = shape.iter().product();
        if data.len() != expected {
            return Err(format!(
                "ragged array: {} numbers for shape {shape:?}",
                data.len()
            ));
        }
        Ok(Array { shape, data })
    }
}

fn flatten(v: &Value, out: &mut Vec<f64>) -> Result<(), String> {
    match v {
        Value::Array(items) => items.iter().try_for_each(|i| flatten(i, out)),
        Value::Number(n) => {
            out.push(n.as_f64().ok_or("bad number")?);
            Ok(())
        }
        other => Err(format!("expected a number or array, found {other}")),
    }
}

/// Norm-wise relative comparison `max|c - r| <= rtol * max|r|` (the README's rule); on failure
/// names the key, the worst element's index and both values.
pub fn compare(key: &str, candidate: &[f64], reference: &[f64], rtol: f64) -> Result<(), String> {
    if candidate.len() != reference.len() {
        return Err(format!(
            "{key}: {} elements, reference has {}",
            candidate.len(),
            reference.len()
        ));
    }
    let scale = reference.iter().fold(0.0f64, |m, r| m.max(r.abs()));
    let (mut worst, mut worst_i) = (0.0f64, 0);
    for (i, (c, r)) in candidate.iter().zip(reference).enumerate() {
        let d = (c - r).abs();
        if d > worst || d.is_nan() {
            worst = if d.is_nan() { f64::INFINITY } else { d };
            worst_i = i;
        }
    }
    if worst <= rtol * scale {
        Ok(())
    } else {
        Err(format!(
            "{key}: worst element {worst_i} is {} (reference {}), |diff| {worst:e} > {rtol:e} * {scale:e}",
            candidate[worst_i], reference[worst_i]
        ))
    }
}

/// Scalar relative comparison `|c - r| <= rtol |r|`.
pub fn compare_scalar(key: &str, candidate: f64, reference: f64, rtol: f64) -> Result<(), String> {
    if (candidate - reference).abs() <= rtol * reference.abs() {
        Ok(())
    } else {
        Err(format!("{key}: {candidate} vs reference {reference}"))
    }
}
