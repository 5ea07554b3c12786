//! Plain-data recordings of a rollout for a person to look at: per control step the pose of
//! every hand link and object, the chamber pressures and the object's markers. gps-cli writes
//! them to MCAP and draws them in `eval --trace`'s HTML pages.

use serde::{Deserialize, Serialize};

/// The collision shape of a recorded body in its own frame, for drawing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum BodyShape {
    /// A box with the given half extents (m), centred at `offset_m`.
    Cuboid {
        half_extents_m: [f64; 3],
        offset_m: [f64; 3],
    },
    /// A capsule along the body's z axis: cylinder half height and radius (m), centred at
    /// `offset_m`.
    CapsuleZ {
        half_height_m: f64,
        radius_m: f64,
        offset_m: [f64; 3],
    },
    /// A cylinder along the body's z axis, centred at `offset_m`.
    CylinderZ {
        half_height_m: f64,
        radius_m: f64,
        offset_m: [f64; 3],
    },
}

/// What a recorded body is in the scene, given where hand-sim builds it (`hand.rs`,
/// `objects.rs`), so that what draws a recording tells the hand, the object and the
/// surroundings apart by this role, never by guessing from the body's name. The run log
/// colours the object apart from the rest; the trace page colours each role and only
/// outlines a fixture. Serialised as `hand`, `object`, `fixture`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BodyRole {
    /// A link of the hand: the palm, or a link of a finger or of the thumb.
    Hand,
    /// What the task manipulates: the valve's lever, an abacus bead, the bottle.
    Object,
    /// A fixed part of the surroundings: the bottle's table.
    Fixture,
}

/// A recorded body: its name (`palm`, `index_0` .. `index_4`, `thumb_0` .., `valve_lever`,
/// `bead_yellow`, `bottle`, `table`, ...), its role and its shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedBody {
    pub name: String,
    pub role: BodyRole,
    pub shape: BodyShape,
}

/// A body pose in the task frame: translation (m) and unit quaternion [x, y, z, w].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BodyPose {
    pub translation_m: [f64; 3],
    pub rotation_xyzw: [f64; 4],
}

/// One recorded instant: simulated time (s), every body's pose in `RolloutRecording::bodies`
/// order, the true chamber gauge pressures (kPa) and the true (noise-free) marker positions
/// (m, task frame, in `objects::marker_names` order).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedFrame {
    pub time_s: f64,
    pub poses: Vec<BodyPose>,
    pub gauge_pressures_kpa: Vec<f64>,
    pub markers_m: Vec<[f64; 3]>,
}

/// A rollout as plain data: the bodies, then T + 1 frames (the initial one and one after each
/// control step).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RolloutRecording {
    pub task: String,
    pub condition: String,
    pub seed: u64,
    pub bodies: Vec<RecordedBody>,
    pub frames: Vec<RecordedFrame>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The roles' text is what the trace page's script compares with (`trace_page.html`).
    #[test]
    fn roles_round_trip_through_their_names_and_an_unknown_one_is_refused() {
        for (role, name) in [
            (BodyRole::Hand, "hand"),
            (BodyRole::Object, "object"),
            (BodyRole::Fixture, "fixture"),
        ] {
            let json = serde_json::to_string(&role).unwrap();
            assert_eq!(json, format!("\"{name}\""));
            assert_eq!(serde_json::from_str::<BodyRole>(&json).unwrap(), role);
        }
        let err = serde_json::from_str::<BodyRole>("\"finger\"").unwrap_err();
        assert!(err.to_string().contains("`finger`"), "{err}");
    }
}
