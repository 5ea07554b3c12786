//! Everything a training run carries from one outer iteration to the next: the checkpoint
//! written after every iteration, from which `--resume` continues bit for bit.

use lfd_core::badmm::BadmmDuals;
use lfd_core::dynamics_fit::DynamicsPriorGmm;
use lfd_core::policy_linearisation::PolicyPriorGmm;
use lfd_core::{LinearDynamics, LinearGaussianController, QuadraticCost};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::atomic::write_atomic;
use crate::config::TrainConfig;
use crate::error::CliError;
use crate::policy::PolicySnapshot;

/// The checkpoint format version.
pub const CHECKPOINT_FORMAT_VERSION: u32 = 2;

/// What the step-size rule needs of the previous iteration for one condition: the
/// controller that drew its samples and the dynamics, initial state, cost, policy
/// linearisation and policy weights estimated from them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PreviousIteration {
    pub controller: LinearGaussianController,
    pub dynamics: LinearDynamics,
    pub initial_mean: Vec<f64>,
    pub initial_covariance: Vec<f64>,
    pub cost: QuadraticCost,
    pub policy_linearisation: LinearGaussianController,
    pub policy_weight: Vec<f64>,
    /// KL of the controller update made at that iteration.
    pub update_kl: f64,
}

/// The per-condition part of the training state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionState {
    /// The condition's index in the scene.
    pub condition: usize,
    pub name: String,
    /// The local controller that samples this iteration.
    pub controller: LinearGaussianController,
    /// η, the KL multiplier the next η search starts from.
    pub kl_multiplier: f64,
    /// The step-size multiplier of the KL bound.
    pub step_multiplier: f64,
    /// BADMM's Lagrange multipliers and policy weights ν_t.
    pub duals: BadmmDuals,
    /// The GMM prior of this condition's dynamics fit, over its own samples (as in the
    /// reference, where each condition has its own).
    pub dynamics_prior: DynamicsPriorGmm,
    /// The GMM prior of the policy linearisation.
    pub policy_prior: PolicyPriorGmm,
    /// The previous iteration's policy-controller KL per step, for the ν rule.
    pub previous_policy_kl: Option<Vec<f64>>,
    pub previous: Option<PreviousIteration>,
}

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
        let mut state: TrainState = serde_json::from_slice(&bytes)
            .map_err(|e| CliError::file(&path, format!("corrupted checkpoint: {e}")))?;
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
