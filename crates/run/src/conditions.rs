//! The config's top-level `conditions`: the training placements that get a local controller,
//! by name. By default every training placement of the task, in the scene's order; a subset
//! trains fewer controllers (the paper's single-demonstration baselines train one), and the
//! distilled policy is still evaluated at every placement.

use lfd_core::{Environment, Split};

use crate::error::RunError;

/// The key's name, as errors and the TOML file spell it.
pub const KEY: &str = "conditions";

/// The names of `task`'s placements whose split passes `keep`, in the scene's order.
fn placement_names(task: hand_sim::Task, keep: impl Fn(Split) -> bool) -> Vec<String> {
    hand_sim::scene::placements(task)
        .into_iter()
        .filter(|p| keep(p.split))
        .map(|p| p.name)
        .collect()
}

/// The names of `task`'s training placements in the scene's order: the default `conditions`.
pub fn training_placements(task: hand_sim::Task) -> Vec<String> {
    placement_names(task, |split| split == Split::Train)
}

/// Fills in the default `conditions` of a config table that does not set the key, so that the
/// effective config (`--print-config`, the run's saved config) always lists them. A table
/// without a known `task` is left alone (deserialisation or validation then names the key).
pub fn insert_default(table: &mut toml::Table) {
    if table.contains_key(KEY) {
        return;
    }
    let Some(task) = table
        .get("task")
        .and_then(|t| t.as_str())
        .and_then(|t| hand_sim::Task::from_name(t).ok())
    else {
        return;
    };
    let names = training_placements(task)
        .into_iter()
        .map(toml::Value::String)
        .collect();
    table.insert(KEY.into(), toml::Value::Array(names));
}

/// The names of every placement of `task` a controller may be trained at: the default
/// training placements, then the extra ones (`Split::ExtraTrain`), in the scene's order.
pub fn trainable_placements(task: hand_sim::Task) -> Vec<String> {
    placement_names(task, Split::is_training)
}

/// Whether a controller may be trained at a placement of `split`: a training split, or, in
/// a local-bound run (`local_bound = true`), a held-out one.
fn trainable(split: Split, local_bound: bool) -> bool {
    if local_bound {
        matches!(split, Split::Validation | Split::Test)
    } else {
        split.is_training()
    }
}

/// Checks that `names` is a non-empty list of distinct training placements of `task` (the
/// paper's or the extra ones), or, when `local_bound`, exactly one validation or test
/// placement; the message names the key and lists the valid names.
pub fn validate(task: hand_sim::Task, names: &[String], local_bound: bool) -> Result<(), String> {
    if local_bound {
        return validate_local_bound(task, names);
    }
    let valid = trainable_placements(task);
    let expected = format!(
        "expected distinct training placements of task `{}`: {}",
        task.name(),
        valid.join(", ")
    );
    if names.is_empty() {
        return Err(format!("key `{KEY}`: the list is empty; {expected}"));
    }
    let placements = hand_sim::scene::placements(task);
    for (i, name) in names.iter().enumerate() {
        let problem = match placements.iter().find(|p| p.name == *name) {
            None => "is not a placement",
            Some(p) if !p.split.is_training() => {
                return Err(format!(
                    "key `{KEY}`: `{name}` is a {} placement; {expected}",
                    p.split
                ))
            }
            Some(_) if names[..i].contains(name) => "is listed twice",
            Some(_) => continue,
        };
        return Err(format!("key `{KEY}`: `{name}` {problem}; {expected}"));
    }
    Ok(())
}

/// The check of a local-bound run's `conditions`: one validation or test placement.
fn validate_local_bound(task: hand_sim::Task, names: &[String]) -> Result<(), String> {
    let valid = placement_names(task, |split| trainable(split, true));
    let expected = format!(
        "with `local_bound = true` expected exactly one validation or test placement of task \
         `{}`: {}",
        task.name(),
        valid.join(", ")
    );
    match names {
        [name] if valid.contains(name) => Ok(()),
        [name] => Err(format!("key `{KEY}`: `{name}` is not one; {expected}")),
        _ => Err(format!(
            "key `{KEY}`: lists {} placements; {expected}",
            names.len()
        )),
    }
}

/// The scene indices of the (validated) condition `names`, in their listed order.
pub fn scene_indices(
    scene: &hand_sim::Scene,
    names: &[String],
    local_bound: bool,
) -> Result<Vec<usize>, RunError> {
    names
        .iter()
        .map(|name| {
            scene
                .conditions()
                .iter()
                .position(|c| c.name == *name && trainable(c.split, local_bound))
                .ok_or_else(|| RunError::Config {
                    file: "the run's configuration".into(),
                    message: format!(
                        "key `{KEY}`: `{name}` is not a training placement of task `{}`",
                        scene.task().name()
                    ),
                })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn default_is_every_training_placement_in_scene_order() {
        assert_eq!(
            training_placements(hand_sim::Task::Valve),
            ["train_cw", "train_ccw", "train_elsewhere"]
        );
        let mut table: toml::Table = "task = \"valve\"".parse().unwrap();
        insert_default(&mut table);
        assert_eq!(table[KEY].as_array().unwrap().len(), 3, "default filled in");
        let mut table: toml::Table = "task = \"valve\"\nconditions = [\"train_ccw\"]"
            .parse()
            .unwrap();
        insert_default(&mut table);
        assert_eq!(
            table[KEY].as_array().unwrap().len(),
            1,
            "explicit list kept"
        );
    }

    #[test]
    fn subsets_in_any_order_are_valid_and_bad_lists_name_the_valid_ones() {
        let valve = hand_sim::Task::Valve;
        assert!(validate(valve, &names(&["train_elsewhere", "train_cw"]), false).is_ok());
        for (bad, why) in [
            (&[][..], "empty"),
            (&["train_cw", "nowhere"][..], "`nowhere` is not a placement"),
            (&["test_a"][..], "`test_a` is a test placement"),
            (&["train_cw", "train_cw"][..], "`train_cw` is listed twice"),
        ] {
            let message = validate(valve, &names(bad), false).unwrap_err();
            assert!(message.contains("key `conditions`"), "{message}");
            assert!(message.contains(why), "{message}");
            assert!(
                message.contains("train_cw, train_ccw, train_elsewhere"),
                "{message}"
            );
        }
    }

    #[test]
    fn a_local_bound_trains_at_exactly_one_held_out_placement() {
        let valve = hand_sim::Task::Valve;
        for ok in ["val_b", "test_a"] {
            assert!(validate(valve, &names(&[ok]), true).is_ok(), "{ok}");
        }
        for (bad, why) in [
            (&["train_cw"][..], "`train_cw` is not one"),
            (&["extra_a"][..], "`extra_a` is not one"),
            (&["val_a", "val_b"][..], "lists 2 placements"),
            (&[][..], "lists 0 placements"),
        ] {
            let message = validate(valve, &names(bad), true).unwrap_err();
            assert!(message.contains("key `conditions`"), "{message}");
            assert!(message.contains(why), "{message}");
            assert!(message.contains("val_a, val_b"), "{message}");
        }
        let scene = hand_sim::Scene::new(valve, hand_sim::HandParams::default()).unwrap();
        let at = scene_indices(&scene, &names(&["val_b"]), true).unwrap();
        assert_eq!(scene.conditions()[at[0]].name, "val_b");
        assert!(scene_indices(&scene, &names(&["val_b"]), false).is_err());
    }
}
