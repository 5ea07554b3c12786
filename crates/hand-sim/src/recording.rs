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

/// A recorded body: its name (`palm`, `index_0` .. `index_4`, `thumb_0` .., `valve_lever`,
/// `bead_yellow`, `bottle`, `table`, ...) and shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedBody {
    pub name: String,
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
