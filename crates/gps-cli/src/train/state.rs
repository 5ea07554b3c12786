//! Everything a training run carries from one outer iteration to the next: the checkpoint
//! written after every iteration, from which `--resume` continues bit for bit.

use gps::ConditionState;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::atomic::write_atomic;
use crate::config::TrainConfig;
use crate::error::CliError;
use crate::policy::PolicySnapshot;

/// The checkpoint format version.
pub const CHECKPOINT_FORMAT_VERSION: u32 = 2;

/// The whole training state after `completed_iterations` outer iterations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    pub format_version: u32,
    pub config: TrainConfig,
    pub completed_iterations: usize,
    pub conditions: Vec<ConditionState>,
    pub policy: PolicySnapshot,
    /// Whether the policy's normalisation has been fitted (at its first update).
    pub policy_normalised: bool,
}

/// The checkpoint file after iteration `k` (0-based) has completed.
pub fn checkpoint_path(run_dir: &Path, k: usize) -> PathBuf {
    run_dir
        .join("checkpoints")
        .join(format!("iteration-{k:04}.json"))
}

impl TrainState {
    /// Writes the checkpoint of the last completed iteration (atomically).
    pub fn save(&self, run_dir: &Path) -> Result<(), CliError> {
        let k = self.completed_iterations - 1;
        let path = checkpoint_path(run_dir, k);
        std::fs::create_dir_all(run_dir.join("checkpoints"))
            .map_err(|e| CliError::file(&path, e))?;
        let bytes = serde_json::to_vec(self).map_err(|e| CliError::file(&path, e))?;
        write_atomic(&path, &bytes)
    }

    /// Reads the newest checkpoint of a run folder; an unreadable or corrupted newest
    /// checkpoint is an error naming it (not silently skipped).
    pub fn load_latest(run_dir: &Path) -> Result<Option<TrainState>, CliError> {
        let dir = run_dir.join("checkpoints");
        let entries = match std::fs::read_dir(&dir) {
            Ok(e) => e,
            Err(_) => return Ok(None),
        };
        let mut latest: Option<(usize, PathBuf)> = None;
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some(k) = name
                .strip_prefix("iteration-")
                .and_then(|s| s.strip_suffix(".json"))
                .and_then(|s| s.parse::<usize>().ok())
            else {
                continue;
            };
            if latest.as_ref().is_none_or(|(best, _)| k > *best) {
                latest = Some((k, entry.path()));
            }
        }
        let Some((k, path)) = latest else {
            return Ok(None);
        };
        let bytes = std::fs::read(&path).map_err(|e| CliError::file(&path, e))?;
        let corrupted = |e| CliError::file(&path, format!("corrupted checkpoint: {e}"));
        let mut json: serde_json::Value = serde_json::from_slice(&bytes).map_err(corrupted)?;
        if let Some(config) = json.get_mut("config") {
            crate::demo_selection::upgrade_saved_json(config);
        }
        let mut state: TrainState = serde_json::from_value(json).map_err(corrupted)?;
        state.config.fill_default_conditions();
        if state.format_version != CHECKPOINT_FORMAT_VERSION {
            return Err(CliError::file(
                &path,
                format!(
                    "field `format_version`: expected {CHECKPOINT_FORMAT_VERSION}, got {}",
                    state.format_version
                ),
            ));
        }
        if state.completed_iterations != k + 1 {
            return Err(CliError::file(
                &path,
                format!(
                    "corrupted checkpoint: field `completed_iterations` is {}, the file name says {}",
                    state.completed_iterations,
                    k + 1
                ),
            ));
        }
        state
            .policy
            .validate()
            .map_err(|e| CliError::file(&path, format!("corrupted checkpoint: policy {e}")))?;
        Ok(Some(state))
    }
}
