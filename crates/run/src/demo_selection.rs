//! `[demos]`: the demonstration files and how controllers are matched to them. The selection
//! is a tagged enum so that an oracle's assignment exists only with `oracle` and the single
//! demonstration only with `single`; the TOML keeps one flat table
//! (`selection = "oracle"` beside `oracle_assignment = [...]`), read through [`DemoTable`],
//! whose conversion checks which keys go with which selection and names the key at fault.

use serde::{Deserialize, Serialize};

/// How controllers are matched to demonstrations, with the settings only that choice has.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Selection {
    /// The paper's demonstration selection by mixture-KL correspondence weights.
    MixtureKl,
    /// A fixed, hand-made assignment: the demonstration index each training condition follows
    /// (key `oracle_assignment`).
    Oracle { assignment: Vec<usize> },
    /// Every controller follows demonstration `demo` (key `single_demo`).
    Single { demo: usize },
}

/// The demonstrations of a training run and their selection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "DemoTable", into = "DemoTable")]
pub struct DemoConfig {
    /// Demonstration files, relative to the working directory or else the project root.
    pub files: Vec<String>,
    pub selection: Selection,
    /// Multiplies every demonstration's tracking covariance Σ.
    pub tracking_scale: f64,
}

/// The names `selection` takes in the TOML.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum SelectionName {
    MixtureKl,
    Oracle,
    Single,
}

impl SelectionName {
    fn as_str(self) -> &'static str {
        match self {
            SelectionName::MixtureKl => "mixture_kl",
            SelectionName::Oracle => "oracle",
            SelectionName::Single => "single",
        }
    }
}

/// The `[demos]` table as written: serde's internally tagged enums do not combine with
/// `deny_unknown_fields`, so the keys are read flat and paired with the selection in
/// [`DemoConfig::try_from`]. The field order is the order `config.toml` shows them in.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct DemoTable {
    files: Vec<String>,
    selection: SelectionName,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    oracle_assignment: Option<Vec<usize>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    single_demo: Option<usize>,
    tracking_scale: f64,
}

/// The key `demos.<key>` goes only with `selection = "<wanted>"`.
fn only_with(key: &str, wanted: SelectionName, given: SelectionName) -> String {
    format!(
        "key `demos.{key}`: only with selection = \"{}\", but selection is \"{}\"",
        wanted.as_str(),
        given.as_str()
    )
}

impl TryFrom<DemoTable> for DemoConfig {
    type Error = String;

    /// Checks the indices against `files` first, then that each selection has its own key and
    /// no other's; every message names the key.
    fn try_from(table: DemoTable) -> Result<DemoConfig, String> {
        let count = table.files.len();
        if count == 0 {
            return Err("key `demos.files`: at least one demonstration is needed".into());
        }
        if let Some(&i) = table
            .oracle_assignment
            .iter()
            .flatten()
            .find(|&&i| i >= count)
        {
            return Err(format!(
                "key `demos.oracle_assignment`: demonstration index {i} out of range (there are {count})"
            ));
        }
        if let Some(i) = table.single_demo.filter(|&i| i >= count) {
            return Err(format!(
                "key `demos.single_demo`: index {i} out of range (there are {count})"
            ));
        }
        let selection = match (table.selection, table.oracle_assignment, table.single_demo) {
            (SelectionName::MixtureKl, None, None) => Selection::MixtureKl,
            (SelectionName::Oracle, Some(assignment), None) => Selection::Oracle { assignment },
            (SelectionName::Single, None, Some(demo)) => Selection::Single { demo },
            (SelectionName::Oracle, Some(_), Some(_)) => {
                return Err(only_with(
                    "single_demo",
                    SelectionName::Single,
                    SelectionName::Oracle,
                ))
            }
            (SelectionName::Oracle, None, _) => {
                return Err(
                    "key `demos.oracle_assignment`: selection = \"oracle\" needs one \
                            demonstration index per training condition"
                        .into(),
                )
            }
            (SelectionName::Single, _, None) => {
                return Err(
                    "key `demos.single_demo`: selection = \"single\" needs the index \
                            of the demonstration every controller follows"
                        .into(),
                )
            }
            (given, Some(_), _) => {
                return Err(only_with("oracle_assignment", SelectionName::Oracle, given))
            }
            (given, None, Some(_)) => {
                return Err(only_with("single_demo", SelectionName::Single, given))
            }
        };
        Ok(DemoConfig {
            files: table.files,
            selection,
            tracking_scale: table.tracking_scale,
        })
    }
}

impl From<DemoConfig> for DemoTable {
    fn from(config: DemoConfig) -> DemoTable {
        let (selection, oracle_assignment, single_demo) = match config.selection {
            Selection::MixtureKl => (SelectionName::MixtureKl, None, None),
            Selection::Oracle { assignment } => (SelectionName::Oracle, Some(assignment), None),
            Selection::Single { demo } => (SelectionName::Single, None, Some(demo)),
        };
        DemoTable {
            files: config.files,
            selection,
            oracle_assignment,
            single_demo,
            tracking_scale: config.tracking_scale,
        }
    }
}

impl DemoTable {
    /// The `[demos]` of a saved run ([`crate::saved_config`]), which before the selection was
    /// a tagged enum saved `oracle_assignment` and `single_demo` whatever the selection: the
    /// key the selection does not read is dropped, then the table is checked as a user's is.
    /// Never applied to a user's config, where such a key is an error.
    pub(crate) fn saved_into_config(mut self) -> Result<DemoConfig, String> {
        if self.selection != SelectionName::Oracle {
            self.oracle_assignment = None;
        }
        if self.selection != SelectionName::Single {
            self.single_demo = None;
        }
        DemoConfig::try_from(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<DemoConfig, String> {
        let value: toml::Value = toml::from_str(text).map_err(|e| e.to_string())?;
        value.try_into().map_err(|e: toml::de::Error| e.to_string())
    }

    const FILES: &str = "files = [\"a.json\", \"b.json\"]\ntracking_scale = 1.0\n";

    #[test]
    fn each_selection_reads_its_own_key() {
        let oracle = parse(&format!(
            "{FILES}selection = \"oracle\"\noracle_assignment = [1, 0]\n"
        ))
        .unwrap();
        assert_eq!(
            oracle.selection,
            Selection::Oracle {
                assignment: vec![1, 0]
            }
        );
        let single = parse(&format!("{FILES}selection = \"single\"\nsingle_demo = 1\n")).unwrap();
        assert_eq!(single.selection, Selection::Single { demo: 1 });
        let ours = parse(&format!("{FILES}selection = \"mixture_kl\"\n")).unwrap();
        assert_eq!(ours.selection, Selection::MixtureKl);
    }

    #[test]
    fn a_key_of_another_selection_is_refused_naming_it() {
        let err = parse(&format!(
            "{FILES}selection = \"mixture_kl\"\noracle_assignment = [0, 0]\n"
        ))
        .unwrap_err();
        assert!(
            err.contains("demos.oracle_assignment")
                && err.contains("only with selection = \"oracle\""),
            "{err}"
        );
        let err = parse(&format!(
            "{FILES}selection = \"oracle\"\noracle_assignment = [0, 0]\nsingle_demo = 0\n"
        ))
        .unwrap_err();
        assert!(
            err.contains("demos.single_demo") && err.contains("\"oracle\""),
            "{err}"
        );
        let err = parse(&format!("{FILES}selection = \"single\"\n")).unwrap_err();
        assert!(
            err.contains("demos.single_demo") && err.contains("needs"),
            "{err}"
        );
        let err = parse(&format!("{FILES}selection = \"single\"\nsingle_demo = 2\n")).unwrap_err();
        assert!(err.contains("index 2 out of range (there are 2)"), "{err}");
    }

    #[test]
    fn the_table_round_trips_with_only_the_selections_key() {
        let config = DemoConfig {
            files: vec!["a.json".into()],
            selection: Selection::Single { demo: 0 },
            tracking_scale: 2.0,
        };
        let text = toml::to_string(&config).unwrap();
        assert!(!text.contains("oracle_assignment"), "{text}");
        assert_eq!(parse(&text).unwrap(), config);
        let json = serde_json::to_string(&config).unwrap();
        assert_eq!(serde_json::from_str::<DemoConfig>(&json).unwrap(), config);
    }
}
