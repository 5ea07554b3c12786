//! The training log's messages of one iteration, one type each, which training writes
//! ([`crate::train`]) and the run's figures read back ([`crate::run_plots`]): `/metrics`
//! ([`IterationMetrics`]) and `/correspondence/<condition>` ([`Correspondence`]). The JSON
//! Schemas the log carries for them ([`crate::runlog::Schema`]:
//! `schemas/gps.IterationMetrics.json`, `schemas/gps.CorrespondenceWeights.json`) are checked
//! against these types by this module's tests: the same properties, the same required ones,
//! of the same JSON types.
//!
//! Each struct declares its fields in the order of their names. That is the order in which
//! serde_json writes a `serde_json::Value` map (sorted by key; the log's records hold their
//! messages as values, and the messages were built as `json!` maps before these types), so a
//! message serializes byte for byte the same from the struct, from its value, and as the log
//! wrote it before.

use gps::{Timings, UpdateRejection};
use hand_sim::Measures;
use serde::{Deserialize, Serialize};

/// A `/metrics` message (`gps.IterationMetrics`): one outer iteration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(schemars::JsonSchema))]
pub struct IterationMetrics {
    /// Per training condition, in the run's order of the conditions.
    pub conditions: Vec<ConditionMetrics>,
    pub iteration: usize,
    /// The last policy update's loss; None (null) when the iteration did not update the
    /// policy (serde_json writes a non-finite loss as null too). Logs written before it
    /// could be null hold 0 there.
    pub policy_loss: Option<f64>,
    /// The iteration's wall-clock split: the one part of the log that differs between two
    /// runs of the same configuration.
    pub wall_seconds: Timings,
}

/// One condition's entry of a `/metrics` message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(schemars::JsonSchema))]
pub struct ConditionMetrics {
    /// The measures of one noise-free rollout of the sampling controller.
    #[cfg_attr(test, schemars(with = "std::collections::BTreeMap<String, f64>"))]
    pub controller_mean_measures: Measures,
    /// η after the update.
    pub eta: f64,
    /// The KL of the last controller update.
    pub kl: f64,
    /// Its budget ε.
    pub kl_budget: f64,
    /// The samples' mean LfD cost.
    pub mean_cost: f64,
    /// The controller samples' mean measures.
    #[cfg_attr(test, schemars(with = "std::collections::BTreeMap<String, f64>"))]
    pub measures: Measures,
    pub name: String,
    /// The mean policy-controller KL per step after the update.
    pub policy_kl: f64,
    /// The noise-free policy rollouts' mean measures (empty when there were none).
    #[cfg_attr(test, schemars(with = "std::collections::BTreeMap<String, f64>"))]
    pub policy_measures: Measures,
    /// Why the condition kept its controller, if it did (the schema lists the names).
    #[cfg_attr(test, schemars(with = "Option<String>"))]
    pub rejection: Option<UpdateRejection>,
    pub step_multiplier: f64,
    /// Whether the condition kept its controller: `rejection` is not null.
    pub update_rejected: bool,
}

/// A `/correspondence/<condition>` message (`gps.CorrespondenceWeights`): the normalised
/// correspondence weights of one controller, `weights[t][j]` over time steps and
/// demonstrations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(test, derive(schemars::JsonSchema))]
pub struct Correspondence {
    pub condition: String,
    /// The demonstrations' names, in the order of the weights' columns.
    pub demos: Vec<String>,
    pub iteration: usize,
    /// Each demonstration's mean weight over the time steps.
    pub mean_weights: Vec<f64>,
    pub weights: Vec<Vec<f64>>,
}

impl Correspondence {
    /// The message of `condition` at iteration `iteration` from its weights [T, D] as one flat
    /// row-major slice, T = `horizon` and D the number of `demos`.
    pub fn new(
        condition: &str,
        iteration: usize,
        demos: &[String],
        weights: &[f64],
        horizon: usize,
    ) -> Correspondence {
        let d = demos.len();
        let rows: Vec<Vec<f64>> = (0..horizon)
            .map(|t| weights[t * d..(t + 1) * d].to_vec())
            .collect();
        let mean_weights = (0..d)
            .map(|i| rows.iter().map(|r| r[i]).sum::<f64>() / horizon as f64)
            .collect();
        Correspondence {
            condition: condition.to_string(),
            demos: demos.to_vec(),
            iteration,
            mean_weights,
            weights: rows,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runlog::Schema;
    use hand_sim::Measure;
    use schemars::generate::SchemaSettings;
    use serde_json::Value;

    /// The JSON Schema schemars derives from `T`'s serialization, subschemas inlined.
    fn derived<T: schemars::JsonSchema>() -> Value {
        SchemaSettings::draft2020_12()
            .for_serialize()
            .with(|s| s.inline_subschemas = true)
            .into_generator()
            .into_root_schema_for::<T>()
            .to_value()
    }

    fn keys(properties: &Value) -> Vec<&String> {
        properties.as_object().unwrap().keys().collect()
    }

    fn required(schema: &Value) -> Vec<&str> {
        let mut names: Vec<&str> = schema["required"]
            .as_array()
            .map(|r| r.iter().map(|n| n.as_str().unwrap()).collect())
            .unwrap_or_default();
        names.sort();
        names
    }

    /// Asserts that the log's schema `log` describes what the derived schema `derived` of a
    /// type does at `path`: each JSON type `log` names, the same properties with the same
    /// required ones, recursively through objects and arrays. A `log` object without
    /// properties (a map of `additionalProperties`) holds any object whose every property
    /// is such a value.
    fn assert_describes(log: &Value, derived: &Value, path: &str) {
        if let Some(t) = log.get("type") {
            assert_eq!(Some(t), derived.get("type"), "{path}: type");
        }
        match (log.get("properties"), derived.get("properties")) {
            (Some(lp), Some(dp)) => {
                let (mut want, mut got) = (keys(lp), keys(dp));
                want.sort();
                got.sort();
                assert_eq!(want, got, "{path}: properties");
                assert_eq!(required(log), required(derived), "{path}: required");
                for (k, d) in dp.as_object().unwrap() {
                    assert_describes(&lp[k], d, &format!("{path}.{k}"));
                }
            }
            (None, Some(dp)) => {
                let each = log
                    .get("additionalProperties")
                    .unwrap_or_else(|| panic!("{path}: the log's schema names no properties"));
                for (k, d) in dp.as_object().unwrap() {
                    assert_describes(each, d, &format!("{path}.{k}"));
                }
            }
            (Some(_), None) => panic!("{path}: the type has no properties, the log's schema has"),
            (None, None) => {}
        }
        for key in ["items", "additionalProperties"] {
            if let (Some(l), Some(d)) = (log.get(key), derived.get(key)) {
                if l.is_object() {
                    assert_describes(l, d, &format!("{path}[{key}]"));
                }
            }
        }
    }

    fn document(schema: Schema) -> Value {
        serde_json::from_str(schema.json_schema()).unwrap()
    }

    /// A field added to a message type and not to the schema the log carries for it (or
    /// the other way round), made optional in one only, or of another JSON type, fails here.
    #[test]
    fn the_log_schemas_describe_the_message_types() {
        let metrics = document(Schema::Metrics);
        assert_describes(&metrics, &derived::<IterationMetrics>(), "IterationMetrics");
        let correspondence = document(Schema::Correspondence);
        assert_describes(
            &correspondence,
            &derived::<Correspondence>(),
            "Correspondence",
        );

        // The rejection's names (the type is derived as a string): null and every reason.
        // A new reason fails to compile here until it is listed.
        let reasons = |r: UpdateRejection| match r {
            UpdateRejection::KlOverBudget | UpdateRejection::QuuNotPositiveDefinite => r,
        };
        let mut names: Vec<Value> = [
            None,
            Some(reasons(UpdateRejection::KlOverBudget)),
            Some(reasons(UpdateRejection::QuuNotPositiveDefinite)),
        ]
        .iter()
        .map(|r| serde_json::to_value(r).unwrap())
        .collect();
        let listed = &metrics["properties"]["conditions"]["items"]["properties"]["rejection"];
        let mut want = listed["enum"].as_array().unwrap().clone();
        let text = |v: &Value| v.to_string();
        names.sort_by_key(text);
        want.sort_by_key(text);
        assert_eq!(names, want);
    }

    /// The check above fails for a schema that lacks a field of the type, has one the type
    /// lacks, requires one the type does not always write (or the other way round), or
    /// names another JSON type.
    #[test]
    fn the_schema_check_fails_for_a_field_in_one_only() {
        let metrics = document(Schema::Metrics);
        let derived = derived::<IterationMetrics>();
        let fails = |edit: &dyn Fn(&mut Value)| {
            let mut log = metrics.clone();
            edit(&mut log);
            std::panic::catch_unwind(|| assert_describes(&log, &derived, "IterationMetrics"))
                .is_err()
        };
        assert!(!fails(&|_| {}));
        let condition = "/properties/conditions/items";
        assert!(fails(&|log| {
            let c = log.pointer_mut(condition).unwrap();
            c["properties"].as_object_mut().unwrap().remove("policy_kl");
        }));
        assert!(fails(&|log| {
            let c = log.pointer_mut(condition).unwrap();
            c["properties"]["extra"] = serde_json::json!({"type": "number"});
            c["required"].as_array_mut().unwrap().push("extra".into());
        }));
        assert!(fails(&|log| {
            log["required"]
                .as_array_mut()
                .unwrap()
                .retain(|n| n != "policy_loss");
        }));
        assert!(fails(&|log| {
            log["properties"]["iteration"]["type"] = "string".into();
        }));
        assert!(fails(&|log| {
            log["properties"]["wall_seconds"]["additionalProperties"]["type"] = "string".into();
        }));
    }

    fn sample_metrics() -> IterationMetrics {
        let measures = |x: f64| Measures::from([(Measure::RotationDeg, x)]);
        IterationMetrics {
            conditions: vec![
                ConditionMetrics {
                    controller_mean_measures: measures(-21.5),
                    eta: 0.125,
                    kl: 31.0,
                    kl_budget: 30.0,
                    mean_cost: 1.5e3,
                    measures: measures(-20.25),
                    name: "train_centre".into(),
                    policy_kl: 2.5,
                    policy_measures: Measures::new(),
                    rejection: None,
                    step_multiplier: 1.0,
                    update_rejected: false,
                },
                ConditionMetrics {
                    controller_mean_measures: Measures::from([
                        (Measure::YellowCm, 8.0),
                        (Measure::OrangeCm, 0.5),
                        (Measure::RedCm, -0.25),
                    ]),
                    eta: 1e16,
                    kl: 107.0,
                    kl_budget: 30.0,
                    mean_cost: 2.0,
                    measures: measures(f64::NAN),
                    name: "train_left".into(),
                    policy_kl: 0.0,
                    policy_measures: measures(3.0),
                    rejection: Some(UpdateRejection::KlOverBudget),
                    step_multiplier: 0.5,
                    update_rejected: true,
                },
            ],
            iteration: 3,
            policy_loss: None,
            wall_seconds: Timings {
                sampling: 1.0,
                dynamics_fit: 2.0,
                trajectory_optimisation: 3.0,
                policy_training: 4.0,
                policy_linearisation: 5.0,
            },
        }
    }

    /// The messages as the log wrote them before these types (`json!` maps, keys sorted,
    /// a NaN as null), from the struct and from its value alike; and they read back.
    #[test]
    fn messages_serialize_as_the_log_wrote_them_and_read_back() {
        let metrics = sample_metrics();
        let text = serde_json::to_string(&metrics).unwrap();
        assert_eq!(
            text,
            concat!(
                r#"{"conditions":[{"controller_mean_measures":{"rotation_deg":-21.5},"eta":0.125,"#,
                r#""kl":31.0,"kl_budget":30.0,"mean_cost":1500.0,"measures":{"rotation_deg":-20.25},"#,
                r#""name":"train_centre","policy_kl":2.5,"policy_measures":{},"rejection":null,"#,
                r#""step_multiplier":1.0,"update_rejected":false},"#,
                r#"{"controller_mean_measures":{"orange_cm":0.5,"red_cm":-0.25,"yellow_cm":8.0},"#,
                r#""eta":1e+16,"kl":107.0,"kl_budget":30.0,"mean_cost":2.0,"#,
                r#""measures":{"rotation_deg":null},"name":"train_left","policy_kl":0.0,"#,
                r#""policy_measures":{"rotation_deg":3.0},"rejection":"kl_over_budget","#,
                r#""step_multiplier":0.5,"update_rejected":true}],"iteration":3,"#,
                r#""policy_loss":null,"wall_seconds":{"dynamics_fit":2.0,"#,
                r#""policy_linearisation":5.0,"policy_training":4.0,"sampling":1.0,"#,
                r#""trajectory_optimisation":3.0}}"#
            )
        );
        let value = serde_json::to_value(&metrics).unwrap();
        assert_eq!(serde_json::to_string(&value).unwrap(), text);

        // Without the NaN (null does not read back as a number), it reads back as written.
        let mut finite = metrics;
        finite.conditions[1].measures = Measures::new();
        finite.policy_loss = Some(0.5);
        let text = serde_json::to_string(&finite).unwrap();
        assert_eq!(
            serde_json::from_str::<IterationMetrics>(&text).unwrap(),
            finite
        );

        // As the logs since 4075ac9 wrote it: before 23d8ba8 without a rejection, before
        // 9432ff8 without the policy's linearisation time.
        let mut older = serde_json::to_value(&finite).unwrap();
        for c in older["conditions"].as_array_mut().unwrap() {
            c.as_object_mut().unwrap().remove("rejection");
        }
        older["wall_seconds"]
            .as_object_mut()
            .unwrap()
            .remove("policy_linearisation");
        let read = serde_json::from_value::<IterationMetrics>(older).unwrap();
        assert_eq!(read.conditions[1].rejection, None);
        assert_eq!(read.wall_seconds.policy_linearisation, 0.0);

        let demos = ["a".to_string(), "b".to_string()];
        let c = Correspondence::new("train_centre", 2, &demos, &[0.25, 0.75, 0.5, 0.5], 2);
        let text = serde_json::to_string(&c).unwrap();
        assert_eq!(
            text,
            concat!(
                r#"{"condition":"train_centre","demos":["a","b"],"iteration":2,"#,
                r#""mean_weights":[0.375,0.625],"weights":[[0.25,0.75],[0.5,0.5]]}"#
            )
        );
        let value = serde_json::to_value(&c).unwrap();
        assert_eq!(serde_json::to_string(&value).unwrap(), text);
        assert_eq!(serde_json::from_str::<Correspondence>(&text).unwrap(), c);
    }
}
