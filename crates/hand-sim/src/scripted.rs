//! Scripted open-loop pressure sequences per task, the basis of the hand-designed baselines,
//! and the `OpenLoop` policy that plays a sequence regardless of the state.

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

/// The named open-loop sequences of a task.
pub fn sequence_names(task: Task) -> &'static [&'static str] {
    match task {
        Task::Valve => &["ring", "middle"],
        Task::Abacus => &["index", "middle"],
        Task::Bottle => &["grasp"],
    }
}

/// Inflates `chambers` for `inflate_steps` steps, then holds for the rest of the horizon.
fn inflate_then_hold(task: Task, chambers: &[usize], inflate_steps: usize) -> Vec<Vec<f64>> {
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

/// A task's open-loop sequence by name (actions [T][7], chamber order index, middle, ring,
/// little, thumb abduction, thumb base, thumb distal):
/// - valve `ring`: inflate the ring finger for 2 s and hold (designed at `train_cw`, where
///   the ring finger presses the lever 3 cm from its axis; at `test_b` it presses on the axis
///   and at `test_d` it misses); `middle`: the same with the middle finger (designed at
///   `train_ccw`; at `test_a` it misses);
/// - abacus `index` / `middle`: push with that finger alone for 2.4 s and hold (designed at
///   `yellow_at_index` / `yellow_at_middle`);
/// - bottle `grasp`: close all fingers and the thumb's flexion chambers for 2 s and hold
///   through the lift (designed at `train_centre`: the thumb opposes index and middle under
///   the palm; with the bottle 1.5 cm towards +x or beside the little finger the closing
///   fingers tip it over).
pub fn open_loop(task: Task, name: &str) -> Result<Vec<Vec<f64>>, SimError> {
    let seq = match (task, name) {
        (Task::Valve, "ring") => inflate_then_hold(task, &[2], 10),
        (Task::Valve, "middle") => inflate_then_hold(task, &[1], 10),
        (Task::Abacus, "index") => inflate_then_hold(task, &[0], 12),
        (Task::Abacus, "middle") => inflate_then_hold(task, &[1], 12),
        (Task::Bottle, "grasp") => inflate_then_hold(task, &[0, 1, 2, 3, 5, 6], 10),
        _ => {
            return Err(SimError::UnknownSequence {
                task: task.name().into(),
                name: name.into(),
                valid: sequence_names(task).join(", "),
            })
        }
    };
    Ok(seq)
}

/// The `OpenLoop` policy of a named sequence.
pub fn open_loop_policy(task: Task, name: &str) -> Result<OpenLoop, SimError> {
    OpenLoop::new(open_loop(task, name)?)
}
