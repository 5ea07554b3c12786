//! The three manipulation tasks of the paper.

use serde::{Deserialize, Serialize};

use crate::error::SimError;

/// A manipulation task: turning a valve lever, pushing one abacus bead, lifting a bottle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    Valve,
    Abacus,
    Bottle,
}

impl Task {
    /// Every task, in a fixed order.
    pub const ALL: [Task; 3] = [Task::Valve, Task::Abacus, Task::Bottle];

    /// The task's name: `valve`, `abacus` or `bottle`.
    pub fn name(self) -> &'static str {
        match self {
            Task::Valve => "valve",
            Task::Abacus => "abacus",
            Task::Bottle => "bottle",
        }
    }

    /// The task of a name (case-sensitive); unknown names list the valid ones.
    pub fn from_name(name: &str) -> Result<Task, SimError> {
        Task::ALL
            .into_iter()
            .find(|t| t.name() == name)
            .ok_or_else(|| SimError::UnknownTask {
                name: name.to_string(),
                valid: "valve, abacus, bottle".into(),
            })
    }
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
