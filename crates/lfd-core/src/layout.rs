//! The named blocks of the state vector, and which of them form the object-centric part x̄.

use serde::{Deserialize, Serialize};
use std::ops::Range;

use crate::error::{LfdError, Result};

/// What a block of the state vector holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BlockKind {
    /// Chamber gauge pressures, one per chamber, in the environment's unit (hand-sim: 100 kPa).
    Pressures,
    /// Chamber pressure rates, one per chamber, in the environment's unit (hand-sim: 1000 kPa/s).
    PressureRates,
    /// Object marker positions in the task frame (m), three per marker.
    MarkerPositions,
    /// Object marker velocities in the task frame (m/s), three per marker.
    MarkerVelocities,
    /// The hand mount's configuration (the arm's placement of the hand).
    Mount,
}

impl BlockKind {
    /// Whether this block belongs to the object-centric part x̄ of the state.
    pub fn is_object_centric(self) -> bool {
        matches!(
            self,
            BlockKind::MarkerPositions | BlockKind::MarkerVelocities
        )
    }
}

/// One named, contiguous block of the state vector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateBlock {
    pub kind: BlockKind,
    pub size: usize,
}

/// The layout of a task's state vector: its blocks in order, the marker names (in the order
/// their coordinates appear in the marker blocks) and the action size.
///
/// The object-centric blocks (marker positions, then marker velocities) are contiguous, so
/// x̄ is the slice `state[object_range()]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateLayout {
    blocks: Vec<StateBlock>,
    marker_names: Vec<String>,
    action_dim: usize,
}

impl StateLayout {
    /// The soft-hand layout: pressures, pressure rates, marker positions, marker velocities,
    /// mount configuration.
    pub fn soft_hand(
        chambers: usize,
        marker_names: Vec<String>,
        mount_dim: usize,
    ) -> Result<StateLayout> {
        let markers = marker_names.len();
        StateLayout::new(
            vec![
                StateBlock {
                    kind: BlockKind::Pressures,
                    size: chambers,
                },
                StateBlock {
                    kind: BlockKind::PressureRates,
                    size: chambers,
                },
                StateBlock {
                    kind: BlockKind::MarkerPositions,
                    size: 3 * markers,
                },
                StateBlock {
                    kind: BlockKind::MarkerVelocities,
                    size: 3 * markers,
                },
                StateBlock {
                    kind: BlockKind::Mount,
                    size: mount_dim,
                },
            ],
            marker_names,
            chambers,
        )
    }

    /// A layout from explicit blocks. Each kind may appear at most once, the marker blocks
    /// must each hold three numbers per marker, follow each other (positions first) and the
    /// action size must be positive.
    pub fn new(
        blocks: Vec<StateBlock>,
        marker_names: Vec<String>,
        action_dim: usize,
    ) -> Result<StateLayout> {
        if action_dim == 0 {
            return Err(LfdError::InvalidParameter {
                what: "action_dim".into(),
                reason: "must be positive".into(),
            });
        }
        for (i, b) in blocks.iter().enumerate() {
            if blocks[..i].iter().any(|o| o.kind == b.kind) {
                return Err(LfdError::InvalidParameter {
                    what: "blocks".into(),
                    reason: format!("block {:?} appears twice", b.kind),
                });
            }
        }
        let layout = StateLayout {
            blocks,
            marker_names,
            action_dim,
        };
        for kind in [BlockKind::MarkerPositions, BlockKind::MarkerVelocities] {
            let size = layout.block(kind).map_or(0, |r| r.len());
            if size != 3 * layout.marker_names.len() {
                return Err(LfdError::InvalidParameter {
                    what: format!("{kind:?} block"),
                    reason: format!(
                        "holds {size} numbers, expected 3 per marker for {} markers",
                        layout.marker_names.len()
                    ),
                });
            }
        }
        let pos = layout.block(BlockKind::MarkerPositions).unwrap_or(0..0);
        let vel = layout.block(BlockKind::MarkerVelocities).unwrap_or(0..0);
        if !pos.is_empty() && pos.end != vel.start {
            return Err(LfdError::InvalidParameter {
                what: "blocks".into(),
                reason: "marker velocities must directly follow marker positions".into(),
            });
        }
        Ok(layout)
    }

    /// The blocks in order.
    pub fn blocks(&self) -> &[StateBlock] {
        &self.blocks
    }

    /// The marker names, in the order of their coordinates in the marker blocks.
    pub fn marker_names(&self) -> &[String] {
        &self.marker_names
    }

    /// dX, the size of the state vector.
    pub fn state_dim(&self) -> usize {
        self.blocks.iter().map(|b| b.size).sum()
    }

    /// dU, the size of the action vector.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// The index range of a block in the state vector, if the layout has it.
    pub fn block(&self, kind: BlockKind) -> Option<Range<usize>> {
        let mut start = 0;
        for b in &self.blocks {
            if b.kind == kind {
                return Some(start..start + b.size);
            }
            start += b.size;
        }
        None
    }

    /// The index range of x̄, the object-centric part (marker positions then velocities).
    pub fn object_range(&self) -> Range<usize> {
        let pos = self.block(BlockKind::MarkerPositions).unwrap_or(0..0);
        let vel = self.block(BlockKind::MarkerVelocities).unwrap_or(0..0);
        if pos.is_empty() {
            return vel;
        }
        pos.start..pos.end + vel.len()
    }

    /// dX̄, the size of the object-centric part.
    pub fn object_dim(&self) -> usize {
        self.object_range().len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn soft_hand_layout_has_contiguous_object_block() {
        let l = StateLayout::soft_hand(7, vec!["a".into(), "b".into()], 3).unwrap();
        assert_eq!(l.state_dim(), 7 + 7 + 6 + 6 + 3);
        assert_eq!(l.object_range(), 14..26);
        assert_eq!(l.block(BlockKind::Mount), Some(26..29));
        assert_eq!(l.action_dim(), 7);
    }

    #[test]
    fn rejects_marker_block_of_wrong_size() {
        let err = StateLayout::new(
            vec![
                StateBlock {
                    kind: BlockKind::MarkerPositions,
                    size: 4,
                },
                StateBlock {
                    kind: BlockKind::MarkerVelocities,
                    size: 3,
                },
            ],
            vec!["a".into()],
            1,
        )
        .unwrap_err();
        assert!(err.to_string().contains("3 per marker"), "{err}");
    }
}
