//! Scripted open-loop pressure sequences per task ([`Sequence`]), the basis of the
//! hand-designed baselines, and the `OpenLoop` policy that plays a sequence regardless of
//! the state.

use lfd_core::Policy;

use crate::error::SimError;
use crate::pneumatics::CHAMBERS;
use crate::scene::horizon;
use crate::task::Task;

/// Action that keeps a valve open for about 90 % of the control period: 2 sigmoid(3) - 1.
pub const OPEN: f64 = 3.0;

/// A fixed action sequence [T][dU] played regardless of the state; past its end it repeats
/// its last action.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenLoop {
    actions: Vec<Vec<f64>>,
}

impl OpenLoop {
    /// An open-loop policy from a non-empty sequence of finite actions of `CHAMBERS` entries.
    pub fn new(actions: Vec<Vec<f64>>) -> Result<OpenLoop, SimError> {
        if actions.is_empty() {
            return Err(SimError::InvalidAction {
                step: 0,
                reason: "open-loop sequence is empty".into(),
            });
        }
        for (t, a) in actions.iter().enumerate() {
            if a.len() != CHAMBERS {
                return Err(SimError::InvalidAction {
                    step: t,
                    reason: format!("expected {CHAMBERS} components, got {}", a.len()),
                });
            }
            if let Some(i) = a.iter().position(|v| !v.is_finite()) {
                return Err(SimError::InvalidAction {
                    step: t,
                    reason: format!("component {i} is {} (expected a finite number)", a[i]),
                });
            }
        }
        Ok(OpenLoop { actions })
    }

    /// The sequence.
    pub fn actions(&self) -> &[Vec<f64>] {
        &self.actions
    }
}

impl Policy for OpenLoop {
    fn act(&self, t: usize, _state: &[f64], _noise: &[f64], action: &mut [f64]) {
        let a = &self.actions[t.min(self.actions.len() - 1)];
        action.copy_from_slice(a);
    }
}

/// A scripted open-loop sequence: one of the tasks' hand-designed pressure schedules (actions
/// [T][7] in chamber order index, middle, ring, little, thumb abduction, thumb base, thumb
/// distal), each inflating some chambers fully for a while and then holding.
///
/// One variant per task and sequence, so that [`Sequence::actions`], [`Sequence::task`] and
/// [`Sequence::name`] match on every sequence: a new one does not compile until it has all
/// three. A sequence is named within its task (`ring`, `middle`, ...; the valve and the abacus
/// each have a `middle`, different sequences), which is how `eval --sequence`, the reports
/// (`hand_designed_<name>`) and [`std::fmt::Display`] write it; [`Sequence::parse`] reads a
/// task's name and refuses an unknown one with the task's valid names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Sequence {
    /// valve `ring`: inflate the ring finger for 2 s and hold (designed at `train_cw`, where
    /// the ring finger presses the lever 3 cm from its axis; at `test_b` it presses on the
    /// axis and at `test_d` it misses).
    ValveRing,
    /// valve `middle`: the same with the middle finger (designed at `train_ccw`; at `test_a`
    /// it misses).
    ValveMiddle,
    /// abacus `index`: push with the index finger alone for 2.4 s and hold (designed at
    /// `yellow_at_index`).
    AbacusIndex,
    /// abacus `middle`: the same with the middle finger (designed at `yellow_at_middle`).
    AbacusMiddle,
    /// bottle `grasp`: close all fingers and the thumb's flexion chambers for 2 s and hold
    /// through the lift (designed at `train_centre`: the thumb opposes index and middle under
    /// the palm; with the bottle 1.5 cm towards +x or beside the little finger the closing
    /// fingers tip it over).
    BottleGrasp,
}

impl Sequence {
    /// Every sequence, each task's in the order they are listed (the first is the task's
    /// first hand-designed baseline).
    pub const ALL: [Sequence; 5] = [
        Sequence::ValveRing,
        Sequence::ValveMiddle,
        Sequence::AbacusIndex,
        Sequence::AbacusMiddle,
        Sequence::BottleGrasp,
    ];

    /// The task the sequence is played on.
    pub fn task(self) -> Task {
        match self {
            Sequence::ValveRing | Sequence::ValveMiddle => Task::Valve,
            Sequence::AbacusIndex | Sequence::AbacusMiddle => Task::Abacus,
            Sequence::BottleGrasp => Task::Bottle,
        }
    }

    /// The sequence's name within its task.
    pub fn name(self) -> &'static str {
        match self {
            Sequence::ValveRing => "ring",
            Sequence::ValveMiddle | Sequence::AbacusMiddle => "middle",
            Sequence::AbacusIndex => "index",
            Sequence::BottleGrasp => "grasp",
        }
    }

    /// The sequences of `task`, in [`Sequence::ALL`]'s order.
    pub fn of_task(task: Task) -> Vec<Sequence> {
        Sequence::ALL
            .into_iter()
            .filter(|s| s.task() == task)
            .collect()
    }

    /// The sequence of `task` named `name`; an unknown name is an error listing the task's.
    pub fn parse(task: Task, name: &str) -> Result<Sequence, SimError> {
        let sequences = Sequence::of_task(task);
        sequences
            .iter()
            .copied()
            .find(|s| s.name() == name)
            .ok_or_else(|| SimError::UnknownSequence {
                task: task.name().into(),
                name: name.into(),
                valid: sequences
                    .iter()
                    .map(|s| s.name())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// The actions [T][7] over the task's horizon (see the variants).
    pub fn actions(self) -> Vec<Vec<f64>> {
        let task = self.task();
        match self {
            Sequence::ValveRing => inflate_then_hold(task, &[2], 10),
            Sequence::ValveMiddle => inflate_then_hold(task, &[1], 10),
            Sequence::AbacusIndex => inflate_then_hold(task, &[0], 12),
            Sequence::AbacusMiddle => inflate_then_hold(task, &[1], 12),
            Sequence::BottleGrasp => inflate_then_hold(task, &[0, 1, 2, 3, 5, 6], 10),
        }
    }

    /// The `OpenLoop` policy that plays the sequence.
    pub fn policy(self) -> Result<OpenLoop, SimError> {
        OpenLoop::new(self.actions())
    }
}

impl std::fmt::Display for Sequence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Inflates `chambers` fully ([`OPEN`]) for `inflate_steps` steps, then holds with closed
/// valves (0) for the rest of `task`'s horizon: the shape of every scripted sequence, and of
/// the examples' scans over chamber sets.
pub fn inflate_then_hold(task: Task, chambers: &[usize], inflate_steps: usize) -> Vec<Vec<f64>> {
    (0..horizon(task))
        .map(|t| {
            let mut a = vec![0.0; CHAMBERS];
            if t < inflate_steps {
                for &c in chambers {
                    a[c] = OPEN;
                }
            }
            a
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each task's names as they were listed before `Sequence` (`eval --help` and the
    /// reports name them so), and each reads back as its sequence.
    #[test]
    fn names_round_trip_within_their_task_and_unknown_ones_are_refused() {
        let names = |task| {
            Sequence::of_task(task)
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
        };
        assert_eq!(names(Task::Valve), ["ring", "middle"]);
        assert_eq!(names(Task::Abacus), ["index", "middle"]);
        assert_eq!(names(Task::Bottle), ["grasp"]);
        for sequence in Sequence::ALL {
            assert_eq!(
                Sequence::parse(sequence.task(), sequence.name()),
                Ok(sequence)
            );
            let policy = sequence.policy().unwrap();
            assert_eq!(policy.actions().len(), horizon(sequence.task()));
        }
        assert_eq!(
            Sequence::parse(Task::Abacus, "middle"),
            Ok(Sequence::AbacusMiddle)
        );
        let err = Sequence::parse(Task::Valve, "index").unwrap_err();
        assert_eq!(
            err.to_string(),
            "unknown open-loop sequence `index` for task valve: expected one of ring, middle"
        );
        assert!(Sequence::parse(Task::Bottle, "").is_err());
    }
}
