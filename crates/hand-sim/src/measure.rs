//! The tasks' success measures by name: the keys of [`crate::Measures`], of the evaluation
//! reports and of the training log. Code names a measure by its variant, so that a misspelt
//! measure does not compile; the maps keep the names as strings, which is their serialized form.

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
        assert_eq!(seen.len(), 6);
    }
}
