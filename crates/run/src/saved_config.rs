//! The config a run folder keeps, as any version wrote it: its `config.toml` (what `eval`
//! and `--resume` read) and the `config` of each checkpoint. Both are read as a
//! [`SavedConfig`], which takes what earlier versions saved beside the current keys, and
//! converted once, by [`SavedConfig::upgrade`], into the current [`TrainConfig`]: the one
//! place where saved configs are upgraded. A user's config ([`TrainConfig::load`]) is read as
//! `TrainConfig` itself, which refuses those keys naming them: only saved runs are upgraded.
//!
//! What earlier versions saved that the current format does not have:
//! - no `conditions` (before the key existed): those runs trained every training placement;
//! - `demos.oracle_assignment` and `demos.single_demo` with every selection (before the
//!   selection was a tagged enum): the key the selection does not read is dropped;
//! - `dynamics.prior` (never read: every run fitted the GMM prior): dropped.

use serde::{Deserialize, Deserializer};

use crate::config::{
    AlgorithmConfig, BadmmConfig, ControllerConfig, DynamicsConfig, LogSettings, PolicyConfig,
    SampleConfig, TrainConfig,
};
use crate::demo_selection::DemoTable;
use crate::error::Cause;

/// A saved config in any format a version of gps-cli wrote: [`TrainConfig`]'s keys, with
/// `conditions` optional and `[demos]` and `[dynamics]` as they were saved. Its fields are
/// `TrainConfig`'s in the same order; [`SavedConfig::upgrade`] names each, so a field added to
/// `TrainConfig` has to be added here too.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SavedConfig {
    task: hand_sim::Task,
    seed: u64,
    iterations: usize,
    #[serde(default)]
    conditions: Option<Vec<String>>,
    #[serde(default)]
    local_bound: bool,
    demos: DemoTable,
    samples: SampleConfig,
    controller: ControllerConfig,
    trajectory: gps::TrajectorySettings,
    dynamics: SavedDynamics,
    policy: PolicyConfig,
    badmm: BadmmConfig,
    #[serde(default)]
    algorithm: AlgorithmConfig,
    #[serde(default)]
    log: LogSettings,
}

/// `[dynamics]` as saved: [`DynamicsConfig`]'s keys and the earlier versions' `prior`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SavedDynamics {
    regularization: f64,
    max_clusters: usize,
    min_samples_per_cluster: usize,
    max_trajectories: usize,
    strength: f64,
    /// `"gmm"` or `"none"`, saved and never read (every run fitted the GMM prior).
    #[serde(default, rename = "prior")]
    _prior: Option<String>,
}

impl SavedConfig {
    /// The current config the saved run trained with: every training placement of the task
    /// when `conditions` is absent, `[demos]` without the key its selection does not read
    /// ([`DemoTable::saved_into_config`]), `[dynamics]` without `prior`. An error (of
    /// `[demos]`'s checks) names the key.
    pub fn upgrade(self) -> Result<TrainConfig, String> {
        let SavedDynamics {
            regularization,
            max_clusters,
            min_samples_per_cluster,
            max_trajectories,
            strength,
            _prior,
        } = self.dynamics;
        Ok(TrainConfig {
            task: self.task,
            seed: self.seed,
            iterations: self.iterations,
            conditions: self
                .conditions
                .unwrap_or_else(|| crate::conditions::training_placements(self.task)),
            local_bound: self.local_bound,
            demos: self.demos.saved_into_config()?,
            samples: self.samples,
            controller: self.controller,
            trajectory: self.trajectory,
            dynamics: DynamicsConfig {
                regularization,
                max_clusters,
                min_samples_per_cluster,
                max_trajectories,
                strength,
            },
            policy: self.policy,
            badmm: self.badmm,
            algorithm: self.algorithm,
            log: self.log,
        })
    }

    /// Reads a saved config's TOML text and upgrades it; an error names the key (TOML's own
    /// error, kept as it is, or the upgrade's message).
    pub fn from_toml(text: &str) -> Result<TrainConfig, Cause> {
        let saved: SavedConfig = toml::from_str(text)?;
        Ok(saved.upgrade()?)
    }
}

/// Deserialises a saved config (a checkpoint's `config`) as a [`SavedConfig`] and upgrades
/// it: `#[serde(deserialize_with)]` of [`crate::train::state::TrainState`]'s `config`.
pub(crate) fn deserialize_upgraded<'de, D: Deserializer<'de>>(
    deserializer: D,
) -> Result<TrainConfig, D::Error> {
    SavedConfig::deserialize(deserializer)?
        .upgrade()
        .map_err(serde::de::Error::custom)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{DemoConfig, Selection};
    use hand_sim::Task;

    /// The valve preset as the earlier format saved it: no `conditions`, both selections'
    /// keys in `[demos]` whatever the selection, and `dynamics.prior`.
    fn earlier_format(config: &TrainConfig) -> toml::Table {
        let mut table: toml::Table = toml::from_str(&config.to_toml()).unwrap();
        table.remove("conditions");
        let mut demos = table["demos"].as_table().unwrap().clone();
        demos
            .entry("oracle_assignment")
            .or_insert(toml::Value::try_from(vec![0, 0, 0]).unwrap());
        demos
            .entry("single_demo")
            .or_insert(toml::Value::Integer(0));
        table.insert("demos".into(), toml::Value::Table(demos));
        let mut dynamics = table["dynamics"].as_table().unwrap().clone();
        dynamics.insert("prior".into(), toml::Value::String("gmm".into()));
        table.insert("dynamics".into(), toml::Value::Table(dynamics));
        table
    }

    #[test]
    fn a_saved_run_of_the_earlier_format_is_upgraded() {
        let valve = TrainConfig::load(Task::Valve, None).unwrap();
        let text = toml::to_string(&earlier_format(&valve)).unwrap();
        assert!(text.contains("oracle_assignment") && text.contains("prior"));
        let upgraded = SavedConfig::from_toml(&text).unwrap();
        let table: toml::Table = toml::from_str(&upgraded.to_toml()).unwrap();
        let demos: DemoConfig = table["demos"].clone().try_into().unwrap();
        assert_eq!(demos.selection, Selection::MixtureKl);
        assert!(!table["dynamics"].as_table().unwrap().contains_key("prior"));
    }

    /// Whatever format a run folder saved its config in, it reads as the config it trained
    /// with: the current format as it is, the earlier one (from TOML and from a checkpoint's
    /// JSON alike) with the default `conditions`, the selection's own key kept and the
    /// others dropped.
    #[test]
    fn every_saved_format_reads_as_the_config_it_trained_with() {
        let valve = TrainConfig::load(Task::Valve, None).unwrap();
        assert_eq!(SavedConfig::from_toml(&valve.to_toml()).unwrap(), valve);
        let earlier = earlier_format(&valve);
        let from_toml = SavedConfig::from_toml(&toml::to_string(&earlier).unwrap()).unwrap();
        assert_eq!(from_toml, valve);
        let json = serde_json::to_value(&earlier).unwrap();
        let from_json: SavedConfig = serde_json::from_value(json).unwrap();
        assert_eq!(from_json.upgrade().unwrap(), valve);

        let mut oracle = valve.clone();
        oracle.demos.selection = Selection::Oracle {
            assignment: vec![2, 1, 0],
        };
        let upgraded =
            SavedConfig::from_toml(&toml::to_string(&earlier_format(&oracle)).unwrap()).unwrap();
        assert_eq!(upgraded, oracle, "the oracle's own assignment is kept");
    }

    /// The upgrade is for saved runs only: a user's config with a key of the earlier format
    /// is refused, naming the key.
    #[test]
    fn a_users_config_with_a_key_of_the_earlier_format_is_refused_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        for (overlay, needles) in [
            (
                "[dynamics]\nprior = \"gmm\"\n",
                &["unknown field `prior`", "dynamics"][..],
            ),
            (
                "[demos]\nsingle_demo = 0\n",
                &[
                    "key `demos.single_demo`",
                    "only with selection = \"single\"",
                ][..],
            ),
            (
                "[demos]\noracle_assignment = [0, 0, 0]\n",
                &[
                    "key `demos.oracle_assignment`",
                    "only with selection = \"oracle\"",
                ][..],
            ),
        ] {
            let path = dir.path().join("user.toml");
            std::fs::write(&path, overlay).unwrap();
            let message = TrainConfig::load(Task::Valve, Some(&path))
                .unwrap_err()
                .to_string();
            for needle in needles {
                assert!(message.contains(needle), "{overlay}: {message}");
            }
        }
    }
}
