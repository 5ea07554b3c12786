//! The tasks' success measures: the keys of [`crate::Measures`], of the evaluation reports and
//! of the training log. Code names a measure by its variant, so that a misspelt measure does
//! not compile; its serialized form is its name ([`Measure::name`]).
//!
//! Measures order by name ([`Ord`]), so that a map keyed by them (a `BTreeMap`) lists its
//! measures in the order of their names, as maps keyed by the name strings did: every
//! report and log serializes byte for byte as before the keys were typed.

use std::cmp::Ordering;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::task::Task;

/// A success measure of one task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Measure {
    /// Valve: the lever's signed rotation from its start, degrees.
    RotationDeg,
    /// Abacus: the yellow bead's displacement along its rod, centimetres.
    YellowCm,
    /// Abacus: the orange bead's displacement, centimetres.
    OrangeCm,
    /// Abacus: the red bead's displacement, centimetres.
    RedCm,
    /// Bottle: 1 when the bottle was lifted and stayed upright, else 0.
    Success,
    /// Bottle: the bottle base's height above the table, metres.
    HeightM,
}

impl Measure {
    /// Every measure, in the order of [`Measure::of`] over [`Task::ALL`].
    pub const ALL: [Measure; 6] = [
        Measure::RotationDeg,
        Measure::YellowCm,
        Measure::OrangeCm,
        Measure::RedCm,
        Measure::Success,
        Measure::HeightM,
    ];

    /// The measure's key in measure maps, reports and logs.
    pub fn name(self) -> &'static str {
        match self {
            Measure::RotationDeg => "rotation_deg",
            Measure::YellowCm => "yellow_cm",
            Measure::OrangeCm => "orange_cm",
            Measure::RedCm => "red_cm",
            Measure::Success => "success",
            Measure::HeightM => "height_m",
        }
    }

    /// The measures of `task`, in the order reports list them.
    pub fn of(task: Task) -> &'static [Measure] {
        match task {
            Task::Valve => &[Measure::RotationDeg],
            Task::Abacus => &[Measure::YellowCm, Measure::OrangeCm, Measure::RedCm],
            Task::Bottle => &[Measure::Success, Measure::HeightM],
        }
    }
}

/// By name: the order of the names' strings (see the module's doc).
impl Ord for Measure {
    fn cmp(&self, other: &Self) -> Ordering {
        self.name().cmp(other.name())
    }
}

impl PartialOrd for Measure {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// A name that is not a measure's ([`Measure::name`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownMeasure(pub String);

impl std::fmt::Display for UnknownMeasure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let names: Vec<&str> = Measure::ALL.iter().map(|m| m.name()).collect();
        write!(
            f,
            "unknown measure {:?}; the measures are {}",
            self.0,
            names.join(", ")
        )
    }
}

impl std::error::Error for UnknownMeasure {}

impl FromStr for Measure {
    type Err = UnknownMeasure;

    /// The measure named `name` ([`Measure::name`]).
    fn from_str(name: &str) -> Result<Measure, UnknownMeasure> {
        Measure::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| UnknownMeasure(name.to_string()))
    }
}

impl std::fmt::Display for Measure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_the_serialized_forms_and_each_measure_has_one_task() {
        let mut seen = Vec::new();
        for task in Task::ALL {
            for &m in Measure::of(task) {
                assert_eq!(serde_json::to_value(m).unwrap(), m.name());
                assert!(!seen.contains(&m), "{m} listed for two tasks");
                seen.push(m);
            }
        }
        assert_eq!(seen, Measure::ALL);
    }

    /// A map keyed by measures lists them as a map keyed by their names did, so that every
    /// report and log serializes as before the keys were typed.
    #[test]
    fn measures_order_as_their_names_and_maps_of_them_serialize_as_maps_of_names() {
        for a in Measure::ALL {
            for b in Measure::ALL {
                assert_eq!(a.cmp(&b), a.name().cmp(b.name()), "{a} vs {b}");
            }
        }
        let typed: std::collections::BTreeMap<Measure, f64> = Measure::ALL
            .iter()
            .enumerate()
            .map(|(i, &m)| (m, i as f64 + 0.5))
            .collect();
        let named: std::collections::BTreeMap<&str, f64> =
            typed.iter().map(|(m, &v)| (m.name(), v)).collect();
        let text = serde_json::to_string(&typed).unwrap();
        assert_eq!(text, serde_json::to_string(&named).unwrap());
        assert_eq!(
            text,
            r#"{"height_m":5.5,"orange_cm":2.5,"red_cm":3.5,"rotation_deg":0.5,"success":4.5,"yellow_cm":1.5}"#
        );
        let back: std::collections::BTreeMap<Measure, f64> = serde_json::from_str(&text).unwrap();
        assert_eq!(back, typed);
    }

    #[test]
    fn a_name_parses_to_its_measure_and_an_unknown_one_lists_the_names() {
        for m in Measure::ALL {
            assert_eq!(m.name().parse::<Measure>(), Ok(m));
        }
        let err = "rotation".parse::<Measure>().unwrap_err();
        assert_eq!(
            err.to_string(),
            "unknown measure \"rotation\"; the measures are rotation_deg, yellow_cm, orange_cm, \
             red_cm, success, height_m"
        );
        assert!(serde_json::from_str::<Measure>("\"rotation\"").is_err());
    }
}
