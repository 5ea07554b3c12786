//! The task scenes: their placements (conditions), state layout, horizon, and rollouts of a
//! policy on the simulated hand, implementing lfd-core's `Environment`.
//!
//! State (lfd-core's soft-hand layout, every entry O(1)):
//! - pressures: 7 chamber gauge pressures in units of 100 kPa (bar), with sensor noise;
//! - pressure rates: 7 rates in MPa/s (1000 kPa/s), the finite difference of the measured
//!   pressures over the control period (0 at t = 0);
//! - marker positions: 3 per marker, task frame, m, with motion-capture noise;
//! - marker velocities: 3 per marker, m/s, the finite difference of the measured positions;
//! - mount: the hand mount's position in the task frame (x, y, z), m.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rapier3d::prelude::*;

use lfd_core::{BlockKind, ConditionInfo, Environment, Policy, Sample, Split, StateLayout};

use crate::error::SimError;
use crate::hand::Hand;
use crate::objects::{self, Measures, ObjectBodies};
use crate::params::HandParams;
use crate::pneumatics::{Pneumatics, CHAMBERS};
use crate::recording::{BodyPose, RecordedBody, RecordedFrame, RolloutRecording};
use crate::task::Task;

/// State units of the pressure block: kPa per state unit.
pub const PRESSURE_UNIT_KPA: f64 = 100.0;
/// State units of the pressure-rate block: kPa/s per state unit.
pub const PRESSURE_RATE_UNIT_KPA_PER_S: f64 = 1000.0;
/// Size of the mount block: the mount's position (x, y, z).
pub const MOUNT_DIM: usize = 3;
/// Bottle scene: the arm starts lifting the hand at this time (s).
pub const BOTTLE_LIFT_START_S: f64 = 8.0;
/// Bottle scene: duration of the lift (s), a minimum-jerk profile.
pub const BOTTLE_LIFT_DURATION_S: f64 = 2.0;
/// Bottle scene: how far the arm lifts the hand (m).
pub const BOTTLE_LIFT_M: f64 = 0.1;

/// Valve: the fingers' axis line sits this far in -y from the lever's axis (m), so that a
/// straight finger clears the lever face by 8 mm.
const VALVE_FINGER_Y_M: f64 = -0.023;
/// Valve: mount height above the lever centre (m): fingertips 1.5 cm above the lever bottom.
const VALVE_MOUNT_Z_M: f64 = 0.115;
/// Abacus: finger line in -y from the rods (m); straight fingers clear the beads by
/// 0.5 mm.
const ABACUS_FINGER_Y_M: f64 = -0.0205;
/// Abacus: mount height (m): straight fingertips hang 2 cm above the bead bottoms, and the
/// thumb's tip (mount z - 0.062) clears the bead tops by 1.8 cm, so that the bead the index
/// pushes slides under the thumb; a fully curling finger then sweeps its bead to the far end
/// stop (9 cm). Lower, the thumb stops the index's bead at 5.8 cm.
const ABACUS_MOUNT_Z_M: f64 = 0.11;
/// Bottle: finger line in -y from the bottle axis (m); the thumb then sits 1.1 cm from the
/// other side of the bottle.
const BOTTLE_FINGER_Y_M: f64 = -0.045;
/// Bottle: mount offset along x from the bottle's standard place (m): the thumb (at mount
/// x - 0.04) then faces the bottle 1.5 cm off its axis, between the index (x = -0.02) and
/// the middle finger (x = +0.01), so that the thumb opposes the two fingers across it.
const BOTTLE_MOUNT_X_M: f64 = 0.025;
/// Bottle: mount height above the table (m): the palm's underside (mount z + 0.02) rests on
/// the bottle's top, which keeps the squeezed bottle from tipping about the table edge (the
/// fingers press lower than the shorter thumb); fingertips 4 cm above the table.
const BOTTLE_MOUNT_Z_M: f64 = 0.16;

/// One placement of the hand relative to the object: its name, split, where the object
/// stands and where the mount is (task frame, m), and what it is meant to show.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    pub name: String,
    pub split: Split,
    pub object_origin: [f64; 3],
    pub mount: [f64; 3],
    pub purpose: &'static str,
}

fn valve_placement(
    name: &str,
    split: Split,
    valve_x: f64,
    offset_along_lever: f64,
    purpose: &'static str,
) -> Placement {
    Placement {
        name: name.to_string(),
        split,
        object_origin: [valve_x, 0.0, 0.0],
        mount: [
            valve_x + offset_along_lever,
            VALVE_FINGER_Y_M,
            VALVE_MOUNT_Z_M,
        ],
        purpose,
    }
}

/// An abacus placement: the mount stays at x = 0 and the abacus stands with its yellow rod
/// under `finger` (0 index, 1 middle, 2 ring), whose base is at mount x + (finger - 1.5) 0.03.
/// The object, not the hand, moves between placements, so the object-centric demonstrations
/// recorded at different placements differ (by where the beads are).
fn abacus_placement(name: &str, finger: usize, purpose: &'static str) -> Placement {
    Placement {
        name: name.to_string(),
        split: Split::Train,
        object_origin: [(finger as f64 - 1.5) * 0.03, 0.0, 0.0],
        mount: [0.0, ABACUS_FINGER_Y_M, ABACUS_MOUNT_Z_M],
        purpose,
    }
}

fn bottle_placement(name: &str, split: Split, x: f64, y: f64, purpose: &'static str) -> Placement {
    Placement {
        name: name.to_string(),
        split,
        object_origin: [x, y, 0.0],
        mount: [BOTTLE_MOUNT_X_M, BOTTLE_FINGER_Y_M, BOTTLE_MOUNT_Z_M],
        purpose,
    }
}

/// The placements of a task. Finger bases sit at mount x + {-0.045, -0.015, 0.015, 0.045}
/// (index to little); a finger pressing the lever at x < 0 of its axis turns it clockwise
/// (negative rotation), at x > 0 anticlockwise. The valve lever reaches 3 cm either side of
/// its axis and a finger touches it when its axis is within 3.9 cm, so at each valve
/// placement only the fingers within that span can turn it. The placements step the wrist
/// along the lever by half the finger pitch (1.5 cm): at the training placements the finger
/// that turns the lever presses 3 cm from the axis; the test placements lie between them.
///
/// The validation placements (valve and bottle, where generalization is measured) come
/// after the training and test placements, so that every earlier condition keeps its index
/// (and so its random draws). Their hand-object offsets along the task's placement axis
/// differ from every test placement's: the valve's lie a quarter finger pitch (0.75 cm) off
/// the 1.5 cm grid of the training and test offsets, at -3.75, -2.25, -0.75, 0.75, 2.25 and
/// 3.75 cm; the bottle's at -2.5, -1.2, -0.4, 0.4 and 1.2 cm against the test placements'
/// ±0.8 cm. Settings are chosen on training and validation placements; the test placements
/// are for the report.
///
/// The valve's extra training placements (`extra_a`-`extra_f`, after the validation ones)
/// fill the gaps between the paper's three, at -3.375, -1.875, -0.375, 2.625, 0.375 and
/// 3.375 cm (the last two appended later, so the first four keep their indices), so that no
/// two neighbouring training offsets are more than 1.5 cm apart: each lies half way between a
/// validation and a test offset, so neither split gains a training placement. Only a method
/// that lists them in `conditions` (`ours_dense`) trains there.
pub fn placements(task: Task) -> Vec<Placement> {
    match task {
        Task::Valve => VALVE_PLACEMENTS
            .iter()
            .map(|&(name, split, x, offset, purpose)| {
                valve_placement(name, split, x, offset, purpose)
            })
            .collect(),
        Task::Abacus => ABACUS_PLACEMENTS
            .iter()
            .map(|&(name, finger, purpose)| abacus_placement(name, finger, purpose))
            .collect(),
        Task::Bottle => BOTTLE_PLACEMENTS
            .iter()
            .map(|&(name, split, x, y, purpose)| bottle_placement(name, split, x, y, purpose))
            .collect(),
    }
}

/// The valve's placements, in condition order: (name, split, valve x, the wrist's offset
/// along the lever, purpose); see [`placements`].
const VALVE_PLACEMENTS: [(&str, Split, f64, f64, &str); 19] = [
    (
        "train_cw",
        Split::Train,
        0.0,
        -0.045,
        "valve at its standard place, fingers at x = -0.09..0 of its axis: the ring \
         finger (-0.03) turns it clockwise, the little finger presses on the axis, \
         index and middle miss; achievable demo: clockwise",
    ),
    (
        "train_ccw",
        Split::Train,
        0.0,
        0.045,
        "valve at its standard place, fingers at x = 0..0.09: the middle finger (0.03) \
         turns it anticlockwise, the index presses on the axis; achievable demo: \
         anticlockwise at the standard place",
    ),
    (
        "train_elsewhere",
        Split::Train,
        0.04,
        0.015,
        "valve moved 4 cm along +x, fingers at x = -0.03..0.06 of its axis: index \
         clockwise, ring anticlockwise, middle on the axis, little misses; achievable \
         demo: anticlockwise elsewhere, with the ring finger",
    ),
    (
        "test_a",
        Split::Test,
        0.0,
        -0.03,
        "fingers at x = -0.075..0.015: ring (-0.015) clockwise, little (0.015) \
         anticlockwise; index and middle miss",
    ),
    (
        "test_b",
        Split::Test,
        0.0,
        -0.015,
        "fingers at x = -0.06..0.03: middle (-0.03) clockwise, little (0.03) \
         anticlockwise, ring on the axis, index misses",
    ),
    (
        "test_c",
        Split::Test,
        0.0,
        0.0,
        "fingers at x = -0.045..0.045: middle (-0.015) clockwise, ring (0.015) \
         anticlockwise; index and little miss",
    ),
    (
        "test_d",
        Split::Test,
        0.0,
        0.03,
        "fingers at x = -0.015..0.075: index (-0.015) clockwise, middle (0.015) \
         anticlockwise; ring and little miss",
    ),
    (
        "val_a",
        Split::Validation,
        0.0,
        -0.0375,
        "fingers at x = -0.0825..0.0075: ring (-0.0225) clockwise, little (0.0075) \
         near the axis; index and middle miss",
    ),
    (
        "val_b",
        Split::Validation,
        0.0,
        -0.0225,
        "fingers at x = -0.0675..0.0225: middle (-0.0375) at the lever's end, ring \
         (-0.0075) near the axis, little (0.0225) anticlockwise; index misses",
    ),
    (
        "val_c",
        Split::Validation,
        0.0,
        -0.0075,
        "fingers at x = -0.0525..0.0375: middle (-0.0225) clockwise, ring (0.0075) \
         near the axis, little (0.0375) at the lever's end; index misses",
    ),
    (
        "val_d",
        Split::Validation,
        0.0,
        0.0075,
        "fingers at x = -0.0375..0.0525: index (-0.0375) at the lever's end, middle \
         (-0.0075) near the axis, ring (0.0225) anticlockwise; little misses",
    ),
    (
        "val_e",
        Split::Validation,
        0.0,
        0.0225,
        "fingers at x = -0.0225..0.0675: index (-0.0225) clockwise, middle (0.0075) \
         near the axis, ring (0.0375) at the lever's end; little misses",
    ),
    (
        "val_f",
        Split::Validation,
        0.0,
        0.0375,
        "fingers at x = -0.0075..0.0825: index (-0.0075) near the axis, middle \
         (0.0225) anticlockwise; ring and little miss",
    ),
    (
        "extra_a",
        Split::ExtraTrain,
        0.0,
        -0.03375,
        "fingers at x = -0.07875..0.01125: ring (-0.01875) clockwise, little \
         (0.01125) anticlockwise; index and middle miss",
    ),
    (
        "extra_b",
        Split::ExtraTrain,
        0.0,
        -0.01875,
        "fingers at x = -0.06375..0.02625: middle (-0.03375) clockwise at the lever's \
         end, ring (-0.00375) on the axis, little (0.02625) anticlockwise; index misses",
    ),
    (
        "extra_c",
        Split::ExtraTrain,
        0.0,
        -0.00375,
        "fingers at x = -0.04875..0.04125: middle (-0.01875) clockwise, ring \
         (0.01125) anticlockwise; index and little miss",
    ),
    (
        "extra_d",
        Split::ExtraTrain,
        0.0,
        0.02625,
        "fingers at x = -0.01875..0.07125: index (-0.01875) clockwise, middle \
         (0.01125) anticlockwise; ring and little miss",
    ),
    (
        "extra_e",
        Split::ExtraTrain,
        0.0,
        0.00375,
        "fingers at x = -0.04125..0.04875: middle (-0.01125) clockwise, ring \
         (0.01875) anticlockwise; index and little miss",
    ),
    (
        "extra_f",
        Split::ExtraTrain,
        0.0,
        0.03375,
        "fingers at x = -0.01125..0.07875: index (-0.01125) clockwise, middle \
         (0.01875) anticlockwise; ring and little miss",
    ),
];

/// The abacus's placements, in condition order: (name, the finger under the yellow rod,
/// purpose); see [`placements`].
const ABACUS_PLACEMENTS: [(&str, usize, &str); 3] = [
    (
        "yellow_at_index",
        0,
        "abacus at x = -0.045: index faces the yellow bead, middle the red one",
    ),
    (
        "yellow_at_middle",
        1,
        "abacus at x = -0.015: middle faces yellow, index orange, ring red",
    ),
    (
        "yellow_at_ring",
        2,
        "abacus at x = 0.015: ring faces yellow, middle orange, little red",
    ),
];

/// The bottle's placements, in condition order: (name, split, bottle x, bottle y,
/// purpose); see [`placements`].
const BOTTLE_PLACEMENTS: [(&str, Split, f64, f64, &str); 11] = [
    (
        "train_centre",
        Split::Train,
        0.0,
        0.0,
        "bottle at its standard place, between the thumb and index and middle under the palm: \
         the scripted grasp holds it through the lift",
    ),
    (
        "train_left",
        Split::Train,
        0.015,
        0.0,
        "bottle 1.5 cm towards +x: the fingers press it past the thumb, and the scripted \
         grasp tips it over in most samples",
    ),
    (
        "train_right",
        Split::Train,
        -0.015,
        0.0,
        "bottle 1.5 cm towards -x",
    ),
    (
        "train_offset",
        Split::Train,
        0.06,
        0.0,
        "bottle 6 cm towards +x, beside the little finger: a closing hand misses it",
    ),
    (
        "test_a",
        Split::Test,
        0.008,
        0.0,
        "bottle 0.8 cm towards +x",
    ),
    (
        "test_b",
        Split::Test,
        -0.008,
        0.0,
        "bottle 0.8 cm towards -x",
    ),
    (
        "val_a",
        Split::Validation,
        -0.025,
        0.0,
        "bottle 2.5 cm towards -x",
    ),
    (
        "val_b",
        Split::Validation,
        -0.012,
        0.0,
        "bottle 1.2 cm towards -x",
    ),
    (
        "val_c",
        Split::Validation,
        -0.004,
        0.0,
        "bottle 0.4 cm towards -x",
    ),
    (
        "val_d",
        Split::Validation,
        0.004,
        0.0,
        "bottle 0.4 cm towards +x",
    ),
    (
        "val_e",
        Split::Validation,
        0.012,
        0.0,
        "bottle 1.2 cm towards +x",
    ),
];

/// The hand-object offset of `placement` along `task`'s placement axis (m), or `None` for the
/// abacus, which has none: for the valve the wrist's position along the lever relative to the
/// valve's axis (mount x - valve x), for the bottle the bottle's position along the palm
/// (object x). The generalization curve (`offset_placements`) places the hand at such
/// offsets, and draws the named placements at theirs.
pub fn axis_offset_m(task: Task, placement: &Placement) -> Option<f64> {
    match task {
        Task::Valve => Some(placement.mount[0] - placement.object_origin[0]),
        Task::Bottle => Some(placement.object_origin[0]),
        Task::Abacus => None,
    }
}

/// The largest |offset| (m) that `offset_placements` accepts: the valve's fingers then lie
/// wholly beyond the lever's reach, and the bottle beyond the hand's width.
pub const MAX_AXIS_OFFSET_M: f64 = 0.15;

/// The name of the generalization curve's placement at `offset_m`: `offset_<cm>`, the offset
/// in cm with at most two decimals (`offset_-3.25`, `offset_0.5`, `offset_2`).
pub fn offset_placement_name(offset_m: f64) -> String {
    let cm = (offset_m * 10_000.0).round() / 100.0;
    let cm = if cm == 0.0 { 0.0 } else { cm };
    format!("offset_{cm}")
}

/// Placements of split `Offset` at each of `offsets_m` along `task`'s placement axis (see
/// [`axis_offset_m`]): the valve at its standard place with the wrist moved along the lever,
/// or the bottle moved along the palm with the hand at its standard mount. The abacus has no
/// placement axis and gets an error, as do non-finite, repeated or out-of-range offsets.
pub fn offset_placements(task: Task, offsets_m: &[f64]) -> Result<Vec<Placement>, SimError> {
    if task == Task::Abacus {
        return Err(SimError::NoPlacementAxis {
            task: task.name().into(),
        });
    }
    let mut names: Vec<String> = Vec::with_capacity(offsets_m.len());
    let mut out = Vec::with_capacity(offsets_m.len());
    for &offset in offsets_m {
        if !offset.is_finite() || offset.abs() > MAX_AXIS_OFFSET_M {
            return Err(SimError::InvalidOffset {
                offset_m: offset,
                reason: format!("expected a finite offset within ±{MAX_AXIS_OFFSET_M} m"),
            });
        }
        let name = offset_placement_name(offset);
        if names.contains(&name) {
            return Err(SimError::InvalidOffset {
                offset_m: offset,
                reason: format!("`{name}` is given twice (offsets are rounded to 0.01 cm)"),
            });
        }
        let purpose = "a point of the generalization curve";
        out.push(match task {
            Task::Valve => valve_placement(&name, Split::Offset, 0.0, offset, purpose),
            _ => bottle_placement(&name, Split::Offset, offset, 0.0, purpose),
        });
        names.push(name);
    }
    Ok(out)
}

/// Horizon T (control steps at 5 Hz) of a task: valve and abacus 5 s; bottle 12 s, the lift
/// starting at 8 s and ending at 10 s.
pub fn horizon(task: Task) -> usize {
    match task {
        Task::Valve | Task::Abacus => 25,
        Task::Bottle => 60,
    }
}

/// A task scene on the simulated hand. Holds only configuration: every rollout builds its own
/// world, so rollouts are independent, deterministic per seed and safe to run in parallel.
#[derive(Debug, Clone)]
pub struct Scene {
    task: Task,
    params: HandParams,
    layout: StateLayout,
    placements: Vec<Placement>,
    conditions: Vec<ConditionInfo>,
    horizon: usize,
}

/// A world being simulated: rapier, the hand, the objects, the pneumatics.
struct SimWorld {
    world: PhysicsWorld,
    hand: Hand,
    objects: ObjectBodies,
    pneumatics: Pneumatics,
}

/// Minimum-jerk interpolation s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1].
fn minimum_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

impl Scene {
    /// The scene of `task` with hand parameters `params` (validated).
    pub fn new(task: Task, params: HandParams) -> Result<Scene, SimError> {
        Scene::with_placements(task, params, placements(task))
    }

    /// The scene of `task` whose conditions are the generalization curve's placements at
    /// `offsets_m` (see [`offset_placements`]) instead of the task's own.
    pub fn at_offsets(
        task: Task,
        params: HandParams,
        offsets_m: &[f64],
    ) -> Result<Scene, SimError> {
        Scene::with_placements(task, params, offset_placements(task, offsets_m)?)
    }

    fn with_placements(
        task: Task,
        params: HandParams,
        placements: Vec<Placement>,
    ) -> Result<Scene, SimError> {
        params.validate()?;
        let names = objects::marker_names(task)
            .into_iter()
            .map(String::from)
            .collect();
        let layout = StateLayout::soft_hand(CHAMBERS, names, MOUNT_DIM)?;
        let conditions = placements
            .iter()
            .map(|p| ConditionInfo {
                name: p.name.to_string(),
                split: p.split,
            })
            .collect();
        Ok(Scene {
            task,
            params,
            layout,
            placements,
            conditions,
            horizon: horizon(task),
        })
    }

    /// The task.
    pub fn task(&self) -> Task {
        self.task
    }

    /// The hand parameters.
    pub fn params(&self) -> &HandParams {
        &self.params
    }

    /// The placements, in condition order.
    pub fn placements(&self) -> &[Placement] {
        &self.placements
    }

    /// The index of the condition named `name`.
    pub fn condition_index(&self, name: &str) -> Result<usize, SimError> {
        self.placements
            .iter()
            .position(|p| p.name == name)
            .ok_or_else(|| self.unknown_placement(name))
    }

    fn unknown_placement(&self, name: &str) -> SimError {
        SimError::UnknownPlacement {
            task: self.task.name().into(),
            name: name.into(),
            valid: self
                .placements
                .iter()
                .map(|p| p.name.as_str())
                .collect::<Vec<_>>()
                .join(", "),
        }
    }

    fn placement(&self, condition: usize) -> Result<&Placement, SimError> {
        self.placements
            .get(condition)
            .ok_or_else(|| self.unknown_placement(&format!("#{condition}")))
    }

    /// Generalized object coordinates accepted by `markers_at`.
    pub fn object_dofs(&self) -> Vec<&'static str> {
        objects::object_dofs(self.task)
    }

    /// The markers' noise-free task-frame positions with the object of `condition` at
    /// configuration `object_q` (see `object_dofs`). The valve's "elsewhere" demonstration is
    /// the `train_elsewhere` condition, whose valve stands 4 cm along +x.
    pub fn markers_at(
        &self,
        condition: usize,
        object_q: &[f64],
    ) -> Result<Vec<[f64; 3]>, SimError> {
        let placement = self.placement(condition)?;
        let dofs = self.object_dofs();
        if object_q.len() != dofs.len() || object_q.iter().any(|v| !v.is_finite()) {
            return Err(SimError::InvalidObjectConfiguration {
                task: self.task.name().into(),
                reason: format!(
                    "expected {} finite numbers ({}), got {:?}",
                    dofs.len(),
                    dofs.join(", "),
                    object_q
                ),
            });
        }
        Ok(objects::markers_at(
            self.task,
            placement.object_origin,
            object_q,
        ))
    }

    /// Standard deviation of the motion-capture noise on every marker coordinate (m).
    pub fn mocap_noise_m(&self) -> f64 {
        self.params.mocap_noise_m
    }

    /// The success measures read off the last state of a sample (noisy markers).
    pub fn measure(&self, sample: &Sample) -> Result<Measures, SimError> {
        let placement = self.placement(sample.condition)?;
        let t = sample.horizon();
        if t == 0 || sample.state_dim() != self.layout.state_dim() {
            return Err(SimError::InvalidObjectConfiguration {
                task: self.task.name().into(),
                reason: format!(
                    "sample has horizon {t} and state size {}, expected a non-empty sample of \
                     state size {}",
                    sample.state_dim(),
                    self.layout.state_dim()
                ),
            });
        }
        let pos = self
            .layout
            .block(lfd_core::BlockKind::MarkerPositions)
            .unwrap_or(0..0);
        let markers: Vec<[f64; 3]> = sample.state(t - 1)[pos]
            .chunks(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        Ok(objects::measures_from_markers(
            self.task,
            placement.object_origin,
            &markers,
        ))
    }

    /// The mount position at time `time_s` for a rollout that started with the mount at
    /// `start`: fixed, except for the bottle's scripted lift.
    fn mount_at(&self, start: [f64; 3], time_s: f64) -> [f64; 3] {
        match self.task {
            Task::Bottle => {
                let s = minimum_jerk((time_s - BOTTLE_LIFT_START_S) / BOTTLE_LIFT_DURATION_S);
                [start[0], start[1], start[2] + BOTTLE_LIFT_M * s]
            }
            Task::Valve | Task::Abacus => start,
        }
    }

    fn build_world(&self, placement: &Placement, mount: [f64; 3]) -> SimWorld {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -9.81);
        world.integration_parameters.dt = self.params.physics_dt_s as f32;
        world.integration_parameters.num_solver_iterations = self.params.solver_iterations;
        let hand = Hand::build(&mut world, &self.params, mount, self.task == Task::Bottle);
        let objects = objects::build(&mut world, self.task, placement.object_origin);
        SimWorld {
            world,
            hand,
            objects,
            pneumatics: Pneumatics::new(&self.params),
        }
    }

    /// Runs one episode; see `rollout_recorded`. Without `record` the frames stay empty.
    /// Each control step t observes x_t ([`Observation`]), asks the policy for u_t, and
    /// advances the world by one control period.
    fn run(
        &self,
        condition: usize,
        policy: &dyn Policy,
        seed: u64,
        record: bool,
    ) -> Result<(Sample, RolloutRecording, Measures), SimError> {
        let placement = self.placement(condition)?.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mount0 = self.jittered_mount(&placement, &mut rng);
        let mut sim = self.build_world(&placement, mount0);
        let bodies: Vec<(RigidBodyHandle, RecordedBody)> = sim
            .hand
            .bodies()
            .iter()
            .chain(sim.objects.bodies.iter())
            .cloned()
            .collect();
        let mut recording = RolloutRecording {
            task: self.task.name().into(),
            condition: placement.name.clone(),
            seed,
            bodies: bodies.iter().map(|(_, b)| b.clone()).collect(),
            frames: Vec::new(),
        };
        let (dx, du, horizon) = (self.layout.state_dim(), CHAMBERS, self.horizon);
        let period = self.params.control_period_s();
        let mut states = Vec::with_capacity(horizon * dx);
        let mut actions = Vec::with_capacity(horizon * du);
        let mut previous: Option<Observation> = None;
        let mut noise = vec![0.0; du];
        let mut action = vec![0.0; du];
        if record {
            recording.frames.push(frame(&sim, &bodies, 0.0));
        }
        for t in 0..horizon {
            let time = t as f64 * period;
            let observation = self.observe(
                &sim,
                previous.as_ref(),
                self.mount_at(mount0, time),
                &mut rng,
            );
            let state_start = states.len();
            observation.append_to(&self.layout, &mut states);
            previous = Some(observation);

            for n in noise.iter_mut() {
                *n = normal(&mut rng);
            }
            act(policy, t, &states[state_start..], &noise, &mut action)?;
            actions.extend_from_slice(&action);
            self.advance_control_period(&mut sim, &action, mount0, time);
            check_finite(&sim, &bodies, t)?;
            if record {
                recording.frames.push(frame(&sim, &bodies, time + period));
            }
        }
        let true_markers = sim.objects.marker_positions(&sim.world);
        let measures =
            objects::measures_from_markers(self.task, placement.object_origin, &true_markers);
        let sample = Sample::new(condition, seed, dx, du, states, actions)?;
        Ok((sample, recording, measures))
    }

    /// The episode's starting mount: the placement's, moved in x and y by the placement
    /// jitter σ_j: m0 = m + σ_j (ε_x, ε_y, 0), ε ~ N(0, 1) (the episode's first two draws).
    fn jittered_mount(&self, placement: &Placement, rng: &mut ChaCha8Rng) -> [f64; 3] {
        let jitter = self.params.placement_jitter_m;
        [
            placement.mount[0] + jitter * normal(rng),
            placement.mount[1] + jitter * normal(rng),
            placement.mount[2],
        ]
    }

    /// The observation of the world at a control step: the gauge pressures with sensor noise
    /// (in bar), the markers with motion-capture noise, and their finite differences over the
    /// control period Δ from the `previous` observation, (p_t - p_{t-1}) / Δ (zero at t = 0).
    /// Draws the pressure noise first, then the marker noise.
    fn observe(
        &self,
        sim: &SimWorld,
        previous: Option<&Observation>,
        mount: [f64; 3],
        rng: &mut ChaCha8Rng,
    ) -> Observation {
        let period = self.params.control_period_s();
        let pressures: Vec<f64> = (0..CHAMBERS)
            .map(|c| {
                (sim.pneumatics.gauge_kpa(c) + self.params.pressure_noise_kpa * normal(rng))
                    / PRESSURE_UNIT_KPA
            })
            .collect();
        let marker_positions: Vec<f64> = sim
            .objects
            .marker_positions(&sim.world)
            .iter()
            .flatten()
            .map(|&x| x + self.params.mocap_noise_m * normal(rng))
            .collect();
        let pressure_rates: Vec<f64> = match previous {
            Some(prev) => pressures
                .iter()
                .zip(&prev.pressures)
                .map(|(p, q)| (p - q) * PRESSURE_UNIT_KPA / period / PRESSURE_RATE_UNIT_KPA_PER_S)
                .collect(),
            None => vec![0.0; CHAMBERS],
        };
        let marker_velocities: Vec<f64> = match previous {
            Some(prev) => marker_positions
                .iter()
                .zip(&prev.marker_positions)
                .map(|(p, q)| (p - q) / period)
                .collect(),
            None => vec![0.0; 3 * sim.objects.markers.len()],
        };
        Observation {
            pressures,
            pressure_rates,
            marker_positions,
            marker_velocities,
            mount,
        }
    }

    /// Commands `action` to the pneumatics and steps the physics through one control period
    /// (its substeps of `physics_dt_s`), moving the bottle scene's arm along its lift.
    fn advance_control_period(
        &self,
        sim: &mut SimWorld,
        action: &[f64],
        mount0: [f64; 3],
        time: f64,
    ) {
        let dt = self.params.physics_dt_s;
        sim.pneumatics.command(action);
        for s in 0..self.params.physics_steps_per_control() {
            let tau = s as f64 * dt;
            sim.pneumatics.advance(tau, dt);
            sim.hand.apply_pressures(&mut sim.world, &sim.pneumatics);
            if self.task == Task::Bottle {
                let mount = self.mount_at(mount0, time + tau + dt);
                sim.hand.set_lift(&mut sim.world, mount[2] - mount0[2]);
            }
            sim.world.step();
        }
    }

    /// Runs one episode of `policy` from `condition` with randomness from `seed` (placement
    /// jitter, sensor noise, the policy's noise), and returns the sample, the recording of
    /// every body's pose and the pressures per control step, and the success measures of
    /// the true final object state.
    pub fn rollout_recorded(
        &self,
        condition: usize,
        policy: &dyn Policy,
        seed: u64,
    ) -> Result<(Sample, RolloutRecording, Measures), SimError> {
        self.run(condition, policy, seed, true)
    }

    /// Like `rollout_recorded` without the recording: the sample and the true measures.
    pub fn rollout_measured(
        &self,
        condition: usize,
        policy: &dyn Policy,
        seed: u64,
    ) -> Result<(Sample, Measures), SimError> {
        self.run(condition, policy, seed, false)
            .map(|(s, _, m)| (s, m))
    }

    /// Runs `policy` for `steps` control steps from `condition` and returns the flexion joint
    /// angles (rad) of `chamber`'s actuator after each step, and the true gauge pressures:
    /// for tests of the hand's physical behaviour.
    pub fn probe_joint_angles(
        &self,
        condition: usize,
        policy: &dyn Policy,
        chamber: usize,
        steps: usize,
    ) -> Result<Vec<(Vec<f64>, f64)>, SimError> {
        let placement = self.placement(condition)?.clone();
        let mut sim = self.build_world(&placement, placement.mount);
        let state = vec![0.0; self.layout.state_dim()];
        let noise = vec![0.0; CHAMBERS];
        let mut action = vec![0.0; CHAMBERS];
        let mut out = Vec::with_capacity(steps);
        for t in 0..steps {
            action.iter_mut().for_each(|a| *a = 0.0);
            policy.act(t, &state, &noise, &mut action);
            sim.pneumatics.command(&action);
            for s in 0..self.params.physics_steps_per_control() {
                sim.pneumatics.advance(
                    s as f64 * self.params.physics_dt_s,
                    self.params.physics_dt_s,
                );
                sim.hand.apply_pressures(&mut sim.world, &sim.pneumatics);
                sim.world.step();
            }
            out.push((
                sim.hand.joint_angles(&sim.world, chamber),
                sim.pneumatics.gauge_kpa(chamber),
            ));
        }
        Ok(out)
    }
}

/// A standard normal draw, ε ~ N(0, 1).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// The observed state x_t of one control step, block by block (module docs for the units).
/// [`Observation::append_to`] is the one place that lays the blocks out, in the order of the
/// scene's [`StateLayout`] (`StateLayout::soft_hand`).
#[derive(Debug, Clone)]
struct Observation {
    pressures: Vec<f64>,
    pressure_rates: Vec<f64>,
    marker_positions: Vec<f64>,
    marker_velocities: Vec<f64>,
    mount: [f64; 3],
}

impl Observation {
    /// The values of the block `kind`.
    fn block(&self, kind: BlockKind) -> &[f64] {
        match kind {
            BlockKind::Pressures => &self.pressures,
            BlockKind::PressureRates => &self.pressure_rates,
            BlockKind::MarkerPositions => &self.marker_positions,
            BlockKind::MarkerVelocities => &self.marker_velocities,
            BlockKind::Mount => &self.mount,
        }
    }

    /// Appends the state to `states`, one block after the other in `layout`'s order.
    fn append_to(&self, layout: &StateLayout, states: &mut Vec<f64>) {
        for block in layout.blocks() {
            states.extend_from_slice(self.block(block.kind));
        }
    }
}

/// Asks `policy` for the action u_t at step `t` from `state` and the policy noise `noise`
/// (into `action`, zeroed first); a non-finite component is an error.
fn act(
    policy: &dyn Policy,
    t: usize,
    state: &[f64],
    noise: &[f64],
    action: &mut [f64],
) -> Result<(), SimError> {
    action.iter_mut().for_each(|a| *a = 0.0);
    policy.act(t, state, noise, action);
    match action.iter().position(|a| !a.is_finite()) {
        Some(i) => Err(SimError::InvalidAction {
            step: t,
            reason: format!("component {i} is {} (expected a finite number)", action[i]),
        }),
        None => Ok(()),
    }
}

/// After step `t`: the first hand link or object body whose position is not finite is a
/// diverged simulation, named by its recorded name.
fn check_finite(
    sim: &SimWorld,
    bodies: &[(RigidBodyHandle, RecordedBody)],
    t: usize,
) -> Result<(), SimError> {
    let Some(h) = sim
        .hand
        .links()
        .iter()
        .chain(sim.objects.bodies.iter().map(|(h, _)| h))
        .find(|&&h| !sim.world.bodies[h].translation().is_finite())
    else {
        return Ok(());
    };
    let name = bodies
        .iter()
        .find(|(b, _)| b == h)
        .map_or("a body".to_string(), |(_, r)| r.name.clone());
    Err(SimError::Diverged {
        step: t,
        what: format!("the position of {name}"),
    })
}

fn frame(sim: &SimWorld, bodies: &[(RigidBodyHandle, RecordedBody)], time_s: f64) -> RecordedFrame {
    let poses = bodies
        .iter()
        .map(|(h, _)| {
            let p = sim.world.bodies[*h].position();
            let (t, r) = (p.translation, p.rotation);
            BodyPose {
                translation_m: [t.x as f64, t.y as f64, t.z as f64],
                rotation_xyzw: [r.x as f64, r.y as f64, r.z as f64, r.w as f64],
            }
        })
        .collect();
    RecordedFrame {
        time_s,
        poses,
        gauge_pressures_kpa: (0..CHAMBERS).map(|c| sim.pneumatics.gauge_kpa(c)).collect(),
        markers_m: sim.objects.marker_positions(&sim.world),
    }
}

/// What the simulator reports of an episode besides its sample.
#[derive(Debug, Clone)]
pub struct EpisodeReport {
    /// The success measures of the true final object state.
    pub measures: Measures,
    /// Every body's pose and the pressures per control step, when asked for.
    pub recording: Option<RolloutRecording>,
}

impl Environment for Scene {
    type Error = SimError;
    type Report = EpisodeReport;

    fn layout(&self) -> &StateLayout {
        &self.layout
    }

    fn horizon(&self) -> usize {
        self.horizon
    }

    fn control_rate_hz(&self) -> f64 {
        self.params.control_rate_hz
    }

    fn conditions(&self) -> &[ConditionInfo] {
        &self.conditions
    }

    fn rollout(
        &self,
        condition: usize,
        policy: &dyn Policy,
        seed: u64,
    ) -> Result<Sample, SimError> {
        self.run(condition, policy, seed, false).map(|(s, _, _)| s)
    }

    fn rollout_reported(
        &self,
        condition: usize,
        policy: &dyn Policy,
        seed: u64,
        record: bool,
    ) -> Result<(Sample, EpisodeReport), SimError> {
        let (sample, recording, measures) = self.run(condition, policy, seed, record)?;
        let recording = record.then_some(recording);
        Ok((
            sample,
            EpisodeReport {
                measures,
                recording,
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::BodyRole;

    fn offsets_cm(task: Task, split: Split) -> Vec<f64> {
        placements(task)
            .iter()
            .filter(|p| p.split == split)
            .map(|p| (axis_offset_m(task, p).unwrap() * 1e4).round() / 100.0)
            .collect()
    }

    #[test]
    fn validation_placements_follow_the_others_at_offsets_no_test_placement_has() {
        for task in [Task::Valve, Task::Bottle] {
            let all = placements(task);
            let first_validation = all.iter().position(|p| p.split == Split::Validation);
            let first_validation = first_validation.expect("a validation split");
            assert!(
                all[first_validation..]
                    .iter()
                    .all(|p| matches!(p.split, Split::Validation | Split::ExtraTrain)),
                "{task}: validation (then extra training) placements come last, so earlier \
                 indices are kept"
            );
            let test = offsets_cm(task, Split::Test);
            for v in offsets_cm(task, Split::Validation) {
                assert!(
                    test.iter().all(|t| (t - v).abs() > 0.3),
                    "{task}: validation offset {v} cm too near a test offset {test:?}"
                );
            }
        }
        assert_eq!(
            offsets_cm(Task::Valve, Split::Validation),
            [-3.75, -2.25, -0.75, 0.75, 2.25, 3.75]
        );
        // The extra training placements sit half way between a validation and a test offset,
        // so that neither held-out split gains a training placement nearer than 0.375 cm.
        let extra = offsets_cm(Task::Valve, Split::ExtraTrain);
        assert_eq!(extra, [-3.38, -1.88, -0.38, 2.63, 0.38, 3.38]);
        for held_out in [Split::Validation, Split::Test] {
            for h in offsets_cm(Task::Valve, held_out) {
                assert!(
                    extra.iter().all(|e| (e - h).abs() > 0.36),
                    "{h} near {extra:?}"
                );
            }
        }
        assert_eq!(offsets_cm(Task::Valve, Split::Train), [-4.5, 4.5, 1.5]);
        assert!(placements(Task::Abacus)
            .iter()
            .all(|p| p.split == Split::Train));
    }

    #[test]
    fn offset_placements_are_named_by_their_offset_and_refuse_what_cannot_be_placed() {
        let ps = offset_placements(Task::Valve, &[-0.0325, 0.0, 0.005, 0.02]).unwrap();
        let names: Vec<&str> = ps.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(
            names,
            ["offset_-3.25", "offset_0", "offset_0.5", "offset_2"]
        );
        assert!(ps.iter().all(|p| p.split == Split::Offset));
        // The valve stays at its standard place; the wrist moves along the lever.
        assert_eq!(ps[0].object_origin, [0.0, 0.0, 0.0]);
        assert!((axis_offset_m(Task::Valve, &ps[0]).unwrap() + 0.0325).abs() < 1e-12);
        // The bottle moves along the palm; the mount stays.
        let b = offset_placements(Task::Bottle, &[0.01]).unwrap();
        assert_eq!(b[0].object_origin[0], 0.01);
        assert_eq!(b[0].mount, placements(Task::Bottle)[0].mount);
        assert!(matches!(
            offset_placements(Task::Abacus, &[0.0]),
            Err(SimError::NoPlacementAxis { .. })
        ));
        for bad in [[f64::NAN, 0.0], [0.2, 0.0], [0.01, 0.01]] {
            assert!(
                matches!(
                    offset_placements(Task::Valve, &bad),
                    Err(SimError::InvalidOffset { .. })
                ),
                "{bad:?}"
            );
        }
        let scene = Scene::at_offsets(Task::Valve, HandParams::default(), &[0.01]).unwrap();
        assert_eq!(scene.conditions()[0].name, "offset_1");
        assert_eq!(scene.conditions()[0].split, Split::Offset);
    }

    #[test]
    fn an_observation_fills_every_block_of_the_scene_layout_at_its_range() {
        for task in Task::ALL {
            let scene = Scene::new(task, HandParams::default()).unwrap();
            let markers = scene.layout.marker_names().len();
            let observation = Observation {
                pressures: vec![1.0; CHAMBERS],
                pressure_rates: vec![2.0; CHAMBERS],
                marker_positions: vec![3.0; 3 * markers],
                marker_velocities: vec![4.0; 3 * markers],
                mount: [5.0; MOUNT_DIM],
            };
            let mut state = vec![-1.0];
            observation.append_to(&scene.layout, &mut state);
            assert_eq!(state.len(), 1 + scene.layout.state_dim(), "{task:?}");
            for (kind, value) in [
                (BlockKind::Pressures, 1.0),
                (BlockKind::PressureRates, 2.0),
                (BlockKind::MarkerPositions, 3.0),
                (BlockKind::MarkerVelocities, 4.0),
                (BlockKind::Mount, 5.0),
            ] {
                let range = scene.layout.block(kind).unwrap();
                assert!(
                    state[1..][range].iter().all(|&v| v == value),
                    "{task:?} {kind:?}"
                );
            }
        }
    }

    /// Every scene's bodies carry, from where they are built, the roles that the trace page
    /// and the run log guessed from their names before the role existed: the page's rule
    /// (`palm` and `<chain>_<link index>` are the hand, `table` a fixture, any other name
    /// the object) and the log's object colour (a name starting with `object` or holding
    /// `lever`, `bead` or `bottle`: exactly the objects) agree with it on every body.
    #[test]
    fn every_body_has_the_role_its_name_was_drawn_by() {
        for task in Task::ALL {
            let scene = Scene::new(task, HandParams::default()).unwrap();
            let placement = &scene.placements()[0];
            let sim = scene.build_world(placement, placement.mount);
            let bodies: Vec<&RecordedBody> = sim
                .hand
                .bodies()
                .iter()
                .chain(&sim.objects.bodies)
                .map(|(_, b)| b)
                .collect();
            for body in &bodies {
                let name = body.name.as_str();
                let hand_link = name
                    .rsplit_once('_')
                    .is_some_and(|(_, j)| !j.is_empty() && j.bytes().all(|b| b.is_ascii_digit()));
                let page_role = match name {
                    "palm" => BodyRole::Hand,
                    "table" => BodyRole::Fixture,
                    _ if hand_link => BodyRole::Hand,
                    _ => BodyRole::Object,
                };
                assert_eq!(body.role, page_role, "{task} {name}");
                let log_object = name.starts_with("object")
                    || ["lever", "bead", "bottle"].iter().any(|o| name.contains(o));
                assert_eq!(body.role == BodyRole::Object, log_object, "{task} {name}");
            }
            let count = |role| bodies.iter().filter(|b| b.role == role).count();
            let objects = match task {
                Task::Valve | Task::Bottle => 1,
                Task::Abacus => 3,
            };
            assert_eq!(count(BodyRole::Object), objects, "{task}");
            assert_eq!(count(BodyRole::Fixture), usize::from(task == Task::Bottle));
            assert_eq!(count(BodyRole::Hand), sim.hand.bodies().len(), "{task}");
        }
    }
}
