//! `[algorithm]`: which guided policy search trains the policy (docs/design.md 4.5, 4.8). The
//! paper's BADMM is the default and the table's absence; `kind = "mdgps"` is mirror-descent
//! GPS (beyond the paper), with its own keys `sample_on_policy` and `step_rule`. As with
//! `[demos]` ([`crate::demo_selection`]), the table is read flat ([`AlgorithmTable`]) and
//! converted with checks that name the key at fault, since serde's internally tagged enums
//! do not combine with `deny_unknown_fields`.

use serde::{Deserialize, Serialize};

/// The algorithm of a run and the settings only it has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(try_from = "AlgorithmTable", into = "AlgorithmTable")]
pub enum AlgorithmConfig {
    /// The paper's BADMM (`[trajectory] inner_iterations`, `[badmm]`).
    #[default]
    Badmm,
    /// Mirror-descent GPS: the C-step's KL bound is to the policy's linearisation, then one
    /// S-step per iteration. `[trajectory] inner_iterations` and `[badmm]`'s steps are not
    /// read (`badmm.initial_policy_weight` is the S-step's constant row weight).
    Mdgps {
        /// Sample the policy instead of the controllers from the second iteration on.
        sample_on_policy: bool,
        /// "laplace" (the reference's default) or "mc".
        step_rule: StepRuleName,
    },
}

impl AlgorithmConfig {
    /// Whether this is the default, BADMM (whose table is then not written, so that run
    /// folders of BADMM runs read as before the key existed).
    pub fn is_default(&self) -> bool {
        *self == AlgorithmConfig::Badmm
    }

    /// The algorithm the GPS loop runs.
    pub fn gps_algorithm(&self) -> gps::Algorithm {
        match *self {
            AlgorithmConfig::Badmm => gps::Algorithm::Badmm,
            AlgorithmConfig::Mdgps {
                sample_on_policy,
                step_rule,
            } => gps::Algorithm::Mdgps(gps::MdgpsSettings {
                sample_on_policy,
                step_rule: match step_rule {
                    StepRuleName::Laplace => gps::StepRule::Laplace,
                    StepRuleName::Mc => gps::StepRule::MonteCarlo,
                },
            }),
        }
    }
}

/// The names `kind` takes in the TOML.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum KindName {
    Badmm,
    Mdgps,
}

/// The names `step_rule` takes in the TOML (the reference's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepRuleName {
    /// The Laplace estimates of the policy's linearisation.
    #[default]
    Laplace,
    /// The samples' mean costs (Monte Carlo).
    Mc,
}

/// The `[algorithm]` table as written.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct AlgorithmTable {
    kind: KindName,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    sample_on_policy: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    step_rule: Option<StepRuleName>,
}

impl TryFrom<AlgorithmTable> for AlgorithmConfig {
    type Error = String;

    /// MDGPS's keys with `kind = "badmm"` are refused, naming the key.
    fn try_from(table: AlgorithmTable) -> Result<AlgorithmConfig, String> {
        match table.kind {
            KindName::Badmm => {
                let only = |key: &str| {
                    format!(
                        "key `algorithm.{key}`: only with kind = \"mdgps\", but kind is \"badmm\""
                    )
                };
                if table.sample_on_policy.is_some() {
                    return Err(only("sample_on_policy"));
                }
                if table.step_rule.is_some() {
                    return Err(only("step_rule"));
                }
                Ok(AlgorithmConfig::Badmm)
            }
            KindName::Mdgps => Ok(AlgorithmConfig::Mdgps {
                sample_on_policy: table.sample_on_policy.unwrap_or(false),
                step_rule: table.step_rule.unwrap_or_default(),
            }),
        }
    }
}

impl From<AlgorithmConfig> for AlgorithmTable {
    fn from(config: AlgorithmConfig) -> AlgorithmTable {
        match config {
            AlgorithmConfig::Badmm => AlgorithmTable {
                kind: KindName::Badmm,
                sample_on_policy: None,
                step_rule: None,
            },
            AlgorithmConfig::Mdgps {
                sample_on_policy,
                step_rule,
            } => AlgorithmTable {
                kind: KindName::Mdgps,
                sample_on_policy: Some(sample_on_policy),
                step_rule: Some(step_rule),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::TrainConfig;
    use hand_sim::Task;

    fn load(overlay: &str) -> Result<TrainConfig, String> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("overlay.toml");
        std::fs::write(&path, overlay).unwrap();
        TrainConfig::load(Task::Valve, Some(&path)).map_err(|e| e.to_string())
    }

    #[test]
    fn badmm_is_the_default_and_is_not_written() {
        let valve = TrainConfig::load(Task::Valve, None).unwrap();
        assert_eq!(valve.algorithm, AlgorithmConfig::Badmm);
        assert_eq!(valve.gps_settings().algorithm, gps::Algorithm::Badmm);
        assert!(!valve.to_toml().contains("[algorithm]"));
        let explicit = load("[algorithm]\nkind = \"badmm\"\n").unwrap();
        assert_eq!(explicit, valve);
    }

    #[test]
    fn mdgps_reads_its_keys_and_round_trips() {
        let config = load("[algorithm]\nkind = \"mdgps\"\nsample_on_policy = true\n").unwrap();
        let want = AlgorithmConfig::Mdgps {
            sample_on_policy: true,
            step_rule: StepRuleName::Laplace,
        };
        assert_eq!(config.algorithm, want);
        let settings = config.gps_settings();
        assert!(settings.algorithm.samples_on_policy(1));
        assert!(!settings.algorithm.samples_on_policy(0));
        let text = config.to_toml();
        assert!(text.contains("[algorithm]"), "{text}");
        let again: TrainConfig = toml::from_str(&text).unwrap();
        assert_eq!(again, config);
        let mc = load("[algorithm]\nkind = \"mdgps\"\nstep_rule = \"mc\"\n").unwrap();
        assert_eq!(
            mc.gps_settings().algorithm,
            gps::Algorithm::Mdgps(gps::MdgpsSettings {
                sample_on_policy: false,
                step_rule: gps::StepRule::MonteCarlo,
            })
        );
    }

    #[test]
    fn bad_keys_are_errors_naming_the_key() {
        for (overlay, needle) in [
            (
                "[algorithm]\nkind = \"badmm\"\nsample_on_policy = true\n",
                "algorithm.sample_on_policy",
            ),
            (
                "[algorithm]\nkind = \"badmm\"\nstep_rule = \"mc\"\n",
                "algorithm.step_rule",
            ),
            ("[algorithm]\nkind = \"admm\"\n", "algorithm"),
            (
                "[algorithm]\nkind = \"mdgps\"\nsample_on_policy = 1\n",
                "algorithm",
            ),
            (
                "[algorithm]\nkind = \"mdgps\"\nstep_rule = \"exact\"\n",
                "algorithm",
            ),
            (
                "[algorithm]\nkind = \"mdgps\"\npolicy_sample_mode = \"add\"\n",
                "policy_sample_mode",
            ),
            ("[algorithm]\nsample_on_policy = true\n", "kind"),
        ] {
            let message = load(overlay).unwrap_err();
            assert!(message.contains(needle), "{overlay}: {message}");
        }
    }
}
