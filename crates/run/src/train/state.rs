//! Everything a training run carries from one outer iteration to the next: the checkpoint
//! written after every iteration, from which `--resume` continues bit for bit.
//!
//! # Format (version 5)
//!
//! A checkpoint is two files in `RUN/checkpoints/`:
//!
//! - `iteration-NNNN.safetensors`: every non-empty array of numbers of the state outside
//!   `config` as a 1-D little-endian tensor, `F64` for floats (the policy's f32 weights
//!   widened, exactly), `U64` or `I64` for integers, in the
//!   [safetensors](https://huggingface.co/docs/safetensors) layout, which Python's
//!   `safetensors` package (and so PyTorch and NumPy) reads as it is. A tensor is named by its
//!   array's path in the state, dot-separated: `conditions.0.dynamics_prior.gmm.means`.
//! - `iteration-NNNN.json`: the rest of [`TrainState`] (the config in full, the scalars and
//!   dimensions), with each array moved into the tensors file replaced by
//!   `{"$tensor": NAME}`, and `integrity`: `tensors_file` (the tensors file's name),
//!   `tensors_bytes` and `tensors_sha256` (its length and SHA-256), and `json_sha256`, the
//!   SHA-256 of this JSON document without `integrity` as compact `serde_json` text.
//!
//! Why: the dynamics and policy priors (their trajectory histories and mixtures) are most of
//! the state, about 19 MB of JSON text per valve iteration; as binary f64 each number takes 8
//! bytes and reads back exactly, and the checksums turn a truncated or altered file into an
//! error naming it instead of a different run. The arrays go in a format other programs read
//! rather than a private one, and the JSON stays readable.
//!
//! The tensors file is written first and the JSON last, each atomically ([`write_atomic`]),
//! so a checkpoint exists once its JSON does: a tensors file without its JSON (a run killed
//! between the two) is never read, and is overwritten when the iteration runs again. Which
//! checkpoints a run keeps is the caller's choice: [`remove_older_checkpoints`] leaves only
//! the newest (the default of `train`; `--keep-checkpoints` keeps every iteration's).
//!
//! The mixtures of the priors (`lfd_core::gmm::Gmm`) are stored without their Cholesky
//! factors, which are recomputed from the covariances when read (format 5; format 4 stored
//! them, a third of a valve checkpoint, and is read the same way). Checkpoints of formats 2
//! (one JSON file with every array as text) and 3 (no physics recorded) are refused with an
//! error saying so; such a run can be evaluated but not resumed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use gps::ConditionState;
use gps_policy::PolicySnapshot;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Number, Value};
use sha2::{Digest, Sha256};

use crate::atomic::write_atomic;
use crate::config::TrainConfig;
use crate::error::{Because, Cause, RunError};

/// The checkpoint format version: 5 leaves out the mixtures' Cholesky factors and
/// normalisers, which `lfd_core::gmm::Gmm` recomputes from the covariances when it is read;
/// 4 stored them (and records the simulator's physics, which 3 did not: it was written with
/// two solver iterations per step).
pub const CHECKPOINT_FORMAT_VERSION: u32 = 5;

/// The oldest format this version resumes: a format-4 checkpoint reads as a format-5 one
/// (its stored factors are ignored and recomputed, to the same bits), and the resumed run
/// writes format 5.
const OLDEST_RESUMABLE_FORMAT_VERSION: u32 = 4;

/// The key of the object that stands for an array moved into the tensors file.
const TENSOR_KEY: &str = "$tensor";

/// The key of the checksums in the checkpoint's JSON.
const INTEGRITY_KEY: &str = "integrity";

/// The whole training state after `completed_iterations` outer iterations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    pub format_version: u32,
    /// Read as any version saved it, then upgraded ([`crate::saved_config`]).
    #[serde(deserialize_with = "crate::saved_config::deserialize_upgraded")]
    pub config: TrainConfig,
    /// The simulator's parameters the run samples with: a resumed run must step the same
    /// physics to continue bit for bit ([`TrainState::physics_differences`]).
    pub physics: hand_sim::HandParams,
    pub completed_iterations: usize,
    pub conditions: Vec<ConditionState>,
    pub policy: PolicySnapshot,
    /// Whether the policy's normalisation has been fitted (at its first update).
    pub policy_normalised: bool,
}

/// The checksums of a checkpoint (its JSON's `integrity`).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Integrity {
    tensors_file: String,
    tensors_bytes: u64,
    tensors_sha256: String,
    json_sha256: String,
}

/// The names of the physics parameters in which `saved` (a checkpoint's) differs from
/// `current` (this build's), each as `name: saved value -> current value`; empty when they
/// agree.
pub fn physics_differences(
    saved: &hand_sim::HandParams,
    current: &hand_sim::HandParams,
) -> Vec<String> {
    let as_map = |p: &hand_sim::HandParams| match serde_json::to_value(p) {
        Ok(Value::Object(map)) => map,
        _ => Map::new(),
    };
    let (saved, current) = (as_map(saved), as_map(current));
    current
        .iter()
        .filter(|(key, value)| saved.get(*key) != Some(*value))
        .map(|(key, value)| {
            let was = saved
                .get(key)
                .map_or("nothing".to_string(), Value::to_string);
            format!("{key}: {was} -> {value}")
        })
        .collect()
}

/// The checkpoint's JSON file after iteration `k` (0-based) has completed.
pub fn checkpoint_path(run_dir: &Path, k: usize) -> PathBuf {
    run_dir.join("checkpoints").join(file_name(k, "json"))
}

/// The checkpoint's tensors file after iteration `k` (0-based) has completed.
pub fn tensors_path(run_dir: &Path, k: usize) -> PathBuf {
    run_dir
        .join("checkpoints")
        .join(file_name(k, "safetensors"))
}

fn file_name(k: usize, extension: &str) -> String {
    format!("iteration-{k:04}.{extension}")
}

/// The iteration and extension of a checkpoint file's name (`iteration-NNNN.EXT`).
fn parse_file_name(name: &str) -> Option<(usize, &str)> {
    let (stem, extension) = name.strip_prefix("iteration-")?.split_once('.')?;
    Some((stem.parse().ok()?, extension))
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// An array moved out of the JSON: its element type, length and little-endian bytes.
struct Tensor {
    dtype: Dtype,
    len: usize,
    bytes: Vec<u8>,
}

/// The tensor of `items` if they are all floats, all non-negative integers or all integers.
fn numeric_tensor(items: &[Value]) -> Option<Tensor> {
    let numbers: Vec<&Number> = items
        .iter()
        .map(|v| match v {
            Value::Number(n) => Some(n),
            _ => None,
        })
        .collect::<Option<_>>()?;
    if numbers.is_empty() {
        return None;
    }
    let (dtype, bytes): (Dtype, Vec<u8>) = if numbers.iter().all(|n| n.is_f64()) {
        let values = numbers.iter().filter_map(|n| n.as_f64());
        (Dtype::F64, values.flat_map(f64::to_le_bytes).collect())
    } else if numbers.iter().all(|n| n.is_u64()) {
        let values = numbers.iter().filter_map(|n| n.as_u64());
        (Dtype::U64, values.flat_map(u64::to_le_bytes).collect())
    } else if numbers.iter().all(|n| n.is_i64()) {
        let values = numbers.iter().filter_map(|n| n.as_i64());
        (Dtype::I64, values.flat_map(i64::to_le_bytes).collect())
    } else {
        return None;
    };
    Some(Tensor {
        dtype,
        len: numbers.len(),
        bytes,
    })
}

/// Moves every non-empty array of numbers under `value` into `tensors`, named by its path,
/// and puts `{"$tensor": NAME}` in its place.
fn extract(
    value: &mut Value,
    path: &mut Vec<String>,
    tensors: &mut BTreeMap<String, Tensor>,
) -> Result<(), String> {
    match value {
        Value::Array(items) => {
            if let Some(tensor) = numeric_tensor(items) {
                let name = path.join(".");
                if tensors.insert(name.clone(), tensor).is_some() {
                    return Err(format!("two arrays of the state are named `{name}`"));
                }
                let mut reference = Map::new();
                reference.insert(TENSOR_KEY.into(), Value::String(name));
                *value = Value::Object(reference);
            } else {
                for (i, item) in items.iter_mut().enumerate() {
                    path.push(i.to_string());
                    extract(item, path, tensors)?;
                    path.pop();
                }
            }
        }
        Value::Object(map) => {
            for (key, item) in map.iter_mut() {
                path.push(key.clone());
                extract(item, path, tensors)?;
                path.pop();
            }
        }
        _ => {}
    }
    Ok(())
}

/// The array of a tensor read back.
fn tensor_values(name: &str, view: &TensorView<'_>) -> Result<Vec<Value>, String> {
    let shape = view.shape();
    let data = view.data();
    let words = data.chunks_exact(8).map(|c| {
        let mut word = [0u8; 8];
        word.copy_from_slice(c);
        word
    });
    let values: Vec<Value> = match view.dtype() {
        Dtype::F64 => words
            .map(|w| {
                let x = f64::from_le_bytes(w);
                Number::from_f64(x)
                    .map(Value::Number)
                    .ok_or_else(|| format!("tensor `{name}`: non-finite value {x}"))
            })
            .collect::<Result<_, _>>()?,
        Dtype::U64 => words.map(|w| Value::from(u64::from_le_bytes(w))).collect(),
        Dtype::I64 => words.map(|w| Value::from(i64::from_le_bytes(w))).collect(),
        other => {
            return Err(format!(
                "tensor `{name}`: dtype {other:?}, expected F64, U64 or I64"
            ))
        }
    };
    if shape.len() != 1 || shape[0] != values.len() || data.len() % 8 != 0 {
        return Err(format!(
            "tensor `{name}`: shape {shape:?} over {} bytes, expected one dimension of 8-byte values",
            data.len()
        ));
    }
    Ok(values)
}

/// Puts the tensors back where `{"$tensor": NAME}` stands; counts the tensors used.
fn restore(value: &mut Value, tensors: &SafeTensors<'_>, used: &mut usize) -> Result<(), String> {
    match value {
        Value::Object(map) if map.len() == 1 && map.contains_key(TENSOR_KEY) => {
            let Some(Value::String(name)) = map.get(TENSOR_KEY) else {
                return Err(format!("a `{TENSOR_KEY}` that is not a tensor name"));
            };
            let view = tensors
                .tensor(name)
                .map_err(|_| format!("no tensor `{name}`, which the JSON names"))?;
            *value = Value::Array(tensor_values(name, &view)?);
            *used += 1;
        }
        Value::Object(map) => {
            for item in map.values_mut() {
                restore(item, tensors, used)?;
            }
        }
        Value::Array(items) => {
            for item in items {
                restore(item, tensors, used)?;
            }
        }
        _ => {}
    }
    Ok(())
}

impl TrainState {
    /// Writes the checkpoint of the last completed iteration: the tensors file, then the JSON
    /// (each atomically; module doc).
    pub fn save(&self, run_dir: &Path) -> Result<(), RunError> {
        let k = self.completed_iterations.saturating_sub(1);
        let path = checkpoint_path(run_dir, k);
        let tensors_path = tensors_path(run_dir, k);
        std::fs::create_dir_all(run_dir.join("checkpoints"))
            .map_err(|e| RunError::file(&path, e))?;
        let mut doc = serde_json::to_value(self).map_err(|e| RunError::file(&path, e))?;
        let mut tensors = BTreeMap::new();
        if let Value::Object(map) = &mut doc {
            for (key, item) in map.iter_mut().filter(|(key, _)| *key != "config") {
                extract(item, &mut vec![key.clone()], &mut tensors)
                    .map_err(|e| RunError::file(&path, e))?;
            }
        }
        let views = tensors
            .iter()
            .map(|(name, t)| TensorView::new(t.dtype, vec![t.len], &t.bytes).map(|v| (name, v)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| RunError::file(&tensors_path, e))?;
        let bytes =
            safetensors::serialize(views, &None).map_err(|e| RunError::file(&tensors_path, e))?;
        write_atomic(&tensors_path, &bytes)?;
        let compact = serde_json::to_vec(&doc).map_err(|e| RunError::file(&path, e))?;
        let integrity = Integrity {
            tensors_file: file_name(k, "safetensors"),
            tensors_bytes: bytes.len() as u64,
            tensors_sha256: sha256_hex(&bytes),
            json_sha256: sha256_hex(&compact),
        };
        if let Value::Object(map) = &mut doc {
            let integrity =
                serde_json::to_value(&integrity).map_err(|e| RunError::file(&path, e))?;
            map.insert(INTEGRITY_KEY.into(), integrity);
        }
        let text = serde_json::to_vec_pretty(&doc).map_err(|e| RunError::file(&path, e))?;
        write_atomic(&path, &text)
    }

    /// Reads the newest checkpoint of a run folder (the newest JSON file; module doc); an
    /// unreadable, corrupted or older-format newest checkpoint is an error naming the file
    /// and what is wrong (not silently skipped).
    ///
    /// The stages: the JSON read, its format version (`check_format_version`) and
    /// checksum (`take_checked_integrity`), the tensors file checked against the
    /// checksums (`read_checked_tensors`) and put back in place of the JSON's tensor
    /// references (`restore_tensors`), then the state deserialised and checked
    /// (`state_from_document`).
    pub fn load_latest(run_dir: &Path) -> Result<Option<TrainState>, RunError> {
        let dir = run_dir.join("checkpoints");
        let Some(k) = checkpoint_iterations(&dir, "json").into_iter().max() else {
            return Ok(None);
        };
        let path = checkpoint_path(run_dir, k);
        let bytes = std::fs::read(&path).map_err(|e| RunError::file(&path, e))?;
        let mut doc: Value = serde_json::from_slice(&bytes)
            .map_err(|e| corrupted(&path, Because::aside("not valid JSON", e)))?;
        let Value::Object(map) = &mut doc else {
            return Err(corrupted(&path, "expected a JSON object"));
        };
        // The version first, so that an older run's checkpoint is named as such.
        check_format_version(map, &path)?;
        let integrity = take_checked_integrity(&mut doc, k, &path)?;
        let tensors_path = dir.join(&integrity.tensors_file);
        let json_name = file_name(k, "json");
        let tensor_bytes = read_checked_tensors(&tensors_path, &json_name, &integrity)?;
        restore_tensors(&mut doc, &tensor_bytes, &tensors_path, &json_name)?;
        state_from_document(doc, k, &path).map(Some)
    }
}

/// The error of a checkpoint JSON that is not what this version wrote.
fn corrupted(path: &Path, what: impl Into<Cause>) -> RunError {
    RunError::file_because(path, "corrupted checkpoint", what)
}

/// The error of a checkpoint's tensors file that does not match its JSON.
fn bad_tensors(tensors_path: &Path, what: impl Into<Cause>) -> RunError {
    RunError::file_because(tensors_path, "corrupted checkpoint tensors", what)
}

/// `format_version` must be one this version resumes
/// (`OLDEST_RESUMABLE_FORMAT_VERSION..=CHECKPOINT_FORMAT_VERSION`); an older or newer one is
/// named as such, with what to do instead.
fn check_format_version(map: &Map<String, Value>, path: &Path) -> Result<(), RunError> {
    let version = map.get("format_version");
    match version.and_then(Value::as_u64) {
        Some(v)
            if (u64::from(OLDEST_RESUMABLE_FORMAT_VERSION)
                ..=u64::from(CHECKPOINT_FORMAT_VERSION))
                .contains(&v) =>
        {
            Ok(())
        }
        Some(v) => {
            let by = if v < u64::from(CHECKPOINT_FORMAT_VERSION) {
                "an older"
            } else {
                "a newer"
            };
            Err(RunError::file(
                path,
                format!(
                    "field `format_version`: expected {CHECKPOINT_FORMAT_VERSION} (or \
                     {OLDEST_RESUMABLE_FORMAT_VERSION}), got {v}: \
                     the checkpoint was written by {by} version of gps-cli, whose runs this \
                     version cannot resume (train again with --force; `eval` still reads the \
                     run's policy.json)"
                ),
            ))
        }
        None => Err(corrupted(
            path,
            format!(
                "field `format_version`: expected the number {CHECKPOINT_FORMAT_VERSION}, got {}",
                version.map_or("nothing".to_string(), Value::to_string)
            ),
        )),
    }
}

/// Removes `integrity` from the checkpoint JSON `doc` and checks it: the SHA-256 of the rest
/// as compact text must be its `json_sha256` (the JSON was not changed after it was
/// written), and its `tensors_file` must be iteration k's.
fn take_checked_integrity(doc: &mut Value, k: usize, path: &Path) -> Result<Integrity, RunError> {
    let integrity = doc
        .as_object_mut()
        .and_then(|map| map.remove(INTEGRITY_KEY))
        .ok_or_else(|| corrupted(path, format!("no field `{INTEGRITY_KEY}` (the checksums)")))?;
    let integrity: Integrity = serde_json::from_value(integrity)
        .map_err(|e| corrupted(path, Because::new(format!("field `{INTEGRITY_KEY}`"), e)))?;
    let compact = serde_json::to_vec(&*doc).map_err(|e| corrupted(path, e))?;
    let actual = sha256_hex(&compact);
    if actual != integrity.json_sha256 {
        return Err(corrupted(
            path,
            format!(
                "field `{INTEGRITY_KEY}.json_sha256`: expected {}, but the JSON hashes to \
                 {actual} (the file was changed after it was written)",
                integrity.json_sha256
            ),
        ));
    }
    let expected_name = file_name(k, "safetensors");
    if integrity.tensors_file != expected_name {
        return Err(corrupted(
            path,
            format!(
                "field `{INTEGRITY_KEY}.tensors_file`: expected \"{expected_name}\", got {:?}",
                integrity.tensors_file
            ),
        ));
    }
    Ok(integrity)
}

/// The bytes of the tensors file, whose length and SHA-256 must be those `integrity` (of
/// the JSON `json_name`) records: a truncated, extended or altered file is an error.
fn read_checked_tensors(
    tensors_path: &Path,
    json_name: &str,
    integrity: &Integrity,
) -> Result<Vec<u8>, RunError> {
    let tensor_bytes = std::fs::read(tensors_path).map_err(|e| {
        RunError::file_because(
            tensors_path,
            format!("cannot read the tensors of {json_name}"),
            e,
        )
    })?;
    let len = tensor_bytes.len() as u64;
    if len != integrity.tensors_bytes {
        let how = if len < integrity.tensors_bytes {
            "truncated"
        } else {
            "too long"
        };
        return Err(bad_tensors(
            tensors_path,
            format!(
                "{how}: {len} bytes, expected {} (field `{INTEGRITY_KEY}.tensors_bytes` of {json_name})",
                integrity.tensors_bytes
            ),
        ));
    }
    let actual = sha256_hex(&tensor_bytes);
    if actual != integrity.tensors_sha256 {
        return Err(bad_tensors(
            tensors_path,
            format!(
                "SHA-256 {actual}, expected {} (field `{INTEGRITY_KEY}.tensors_sha256` of \
                 {json_name}): the file was changed after it was written",
                integrity.tensors_sha256
            ),
        ));
    }
    Ok(tensor_bytes)
}

/// Puts every tensor back in place of its `{"$tensor": NAME}` in `doc`; each tensor of the
/// file must be named exactly once.
fn restore_tensors(
    doc: &mut Value,
    tensor_bytes: &[u8],
    tensors_path: &Path,
    json_name: &str,
) -> Result<(), RunError> {
    let tensors = SafeTensors::deserialize(tensor_bytes)
        .map_err(|e| bad_tensors(tensors_path, Because::aside("not a safetensors file", e)))?;
    let mut used = 0;
    restore(doc, &tensors, &mut used).map_err(|what| bad_tensors(tensors_path, what))?;
    if used != tensors.len() {
        return Err(bad_tensors(
            tensors_path,
            format!(
                "{} tensors, of which {json_name} names {used}",
                tensors.len()
            ),
        ));
    }
    Ok(())
}

/// The state from the restored document, brought to this format (its config upgraded by
/// [`crate::saved_config`], the current version), whose `completed_iterations` must be k + 1 and whose policy must
/// be valid.
fn state_from_document(doc: Value, k: usize, path: &Path) -> Result<TrainState, RunError> {
    let mut state: TrainState = serde_path_to_error::deserialize(doc).map_err(|e| {
        corrupted(
            path,
            Because::new(format!("field `{}`", e.path()), e.into_inner()),
        )
    })?;
    state.format_version = CHECKPOINT_FORMAT_VERSION;
    if state.completed_iterations != k + 1 {
        return Err(corrupted(
            path,
            format!(
                "field `completed_iterations` is {}, the file name says {}",
                state.completed_iterations,
                k + 1
            ),
        ));
    }
    state
        .policy
        .validate()
        .map_err(|e| corrupted(path, format!("policy {e}")))?;
    Ok(state)
}

/// The iterations of the checkpoint files `iteration-NNNN.EXTENSION` in `dir`.
fn checkpoint_iterations(dir: &Path, extension: &str) -> Vec<usize> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|entry| {
            let name = entry.file_name();
            let (k, ext) = parse_file_name(name.to_str()?)?;
            (ext == extension).then_some(k)
        })
        .collect()
}

/// Removes the checkpoints of the iterations before `newest` (each one's JSON first, so that
/// no JSON is left without its tensors), so that a run folder holds one checkpoint.
pub fn remove_older_checkpoints(run_dir: &Path, newest: usize) -> Result<(), RunError> {
    let dir = run_dir.join("checkpoints");
    for extension in ["json", "safetensors"] {
        let mut older = checkpoint_iterations(&dir, extension);
        older.retain(|&k| k < newest);
        older.sort_unstable();
        for k in older {
            let path = dir.join(file_name(k, extension));
            std::fs::remove_file(&path)
                .map_err(|e| RunError::file_because(&path, "cannot remove", e))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Moves the arrays of `doc` into a safetensors buffer and back.
    fn round_trip(doc: &Value) -> (Value, Vec<String>) {
        let mut skeleton = doc.clone();
        let mut tensors = BTreeMap::new();
        extract(&mut skeleton, &mut vec!["state".into()], &mut tensors).unwrap();
        let names = tensors.keys().cloned().collect();
        let views: Vec<_> = tensors
            .iter()
            .map(|(n, t)| (n, TensorView::new(t.dtype, vec![t.len], &t.bytes).unwrap()))
            .collect();
        let bytes = safetensors::serialize(views, &None).unwrap();
        let read = SafeTensors::deserialize(&bytes).unwrap();
        let mut used = 0;
        restore(&mut skeleton, &read, &mut used).unwrap();
        assert_eq!(used, read.len());
        (skeleton, names)
    }

    #[test]
    fn arrays_of_numbers_go_into_tensors_and_come_back_exactly() {
        let doc = serde_json::json!({
            "floats": [0.1, -2.5e-300, 1.0, f64::MAX, 5e-324],
            "counts": [0, 3, u64::MAX],
            "offsets": [-1, 2, i64::MIN],
            "mixed": [1, 2.5],
            "empty": [],
            "words": ["a", "b"],
            "nested": [{"w": [1.5f32, 2.0]}, [[3.0], [4.0]]],
            "scalar": 7.25,
        });
        let (back, names) = round_trip(&doc);
        assert_eq!(back, doc);
        assert_eq!(
            names,
            [
                "state.counts",
                "state.floats",
                "state.nested.0.w",
                "state.nested.1.0",
                "state.nested.1.1",
                "state.offsets",
            ]
        );
        // Bit for bit, not only equal as numbers.
        let bits = |v: &Value| -> Vec<u64> {
            v["floats"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap().to_bits())
                .collect()
        };
        assert_eq!(bits(&back), bits(&doc));
    }

    #[test]
    fn a_tensor_the_json_names_must_exist() {
        let mut skeleton = serde_json::json!({"a": {"$tensor": "missing"}});
        let bytes = safetensors::serialize(Vec::<(&str, TensorView<'_>)>::new(), &None).unwrap();
        let read = SafeTensors::deserialize(&bytes).unwrap();
        let error = restore(&mut skeleton, &read, &mut 0).unwrap_err();
        assert!(error.contains("no tensor `missing`"), "{error}");
    }

    #[test]
    fn physics_differences_name_each_changed_parameter() {
        let current = hand_sim::HandParams::default();
        assert!(physics_differences(&current, &current).is_empty());
        let mut saved = current.clone();
        saved.solver_iterations = current.solver_iterations + 1;
        saved.physics_dt_s = 0.002;
        let differences = physics_differences(&saved, &current);
        assert_eq!(differences.len(), 2, "{differences:?}");
        assert!(differences
            .iter()
            .any(|d| d.starts_with("solver_iterations: ")));
        assert!(differences.contains(&"physics_dt_s: 0.002 -> 0.004".to_string()));
    }

    /// A checkpoint that is not JSON is named corrupted, with serde_json's error (its line
    /// and column) in the message and as the source.
    #[test]
    fn a_checkpoint_that_is_not_json_keeps_the_json_error_as_its_source() {
        let run = tempfile::tempdir().unwrap();
        let path = checkpoint_path(run.path(), 0);
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, "{ not json").unwrap();
        let error = TrainState::load_latest(run.path()).unwrap_err();
        let json = crate::error::cause_of::<serde_json::Error>(&error)
            .expect("a JSON error in the source chain");
        assert_eq!(
            error.to_string(),
            format!(
                "{}: corrupted checkpoint: not valid JSON ({json})",
                path.display()
            )
        );
    }

    #[test]
    fn checkpoint_file_names() {
        assert_eq!(parse_file_name("iteration-0012.json"), Some((12, "json")));
        assert_eq!(
            parse_file_name("iteration-0012.safetensors"),
            Some((12, "safetensors"))
        );
        assert_eq!(parse_file_name(".iteration-0012.json.tmp"), None);
        assert_eq!(parse_file_name("iteration-x.json"), None);
    }
}
