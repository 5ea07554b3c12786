//! The manipulated objects of the three scenes: their documented geometry, how they are built
//! in rapier, their motion-capture markers and the success measures read off those markers.
//!
//! Task frame: z up, metres, origin at the object's standard place; the hand's fingers hang
//! down and bend towards +y (see `hand`).

use std::collections::BTreeMap;

use rapier3d::prelude::*;

use crate::hand::{ENVIRONMENT_GROUP, OBJECT_GROUP};
use crate::measure::Measure;
use crate::recording::{BodyRole, BodyShape, RecordedBody};
use crate::task::Task;

/// A task's success measures (valve `rotation_deg`; abacus `yellow_cm`, `orange_cm`, `red_cm`;
/// bottle `success`, `height_m`). Reports and logs serialize the map with the measures'
/// names as keys, in the order of the names ([`Measure`]'s `Ord`).
pub type Measures = BTreeMap<Measure, f64>;

/// Valve lever half extents (m): 6 cm long, 1.2 cm thick, 4 cm tall so that a curling
/// finger keeps contact while its tip rises. The lever is shorter than the fingers' span
/// (9 cm between the index and little finger axes), so at any placement of the hand along it
/// only one or two fingers reach it: a finger reaches when its axis is within the half
/// length plus the finger radius (3.9 cm) of the valve axis, and a finger 4.5 cm out misses by
/// 6 mm. Which finger motion turns the lever therefore changes with the wrist's position
/// along it, the paper's "varying wrist positions along the lever require different finger
/// motions to rotate it".
pub const LEVER_HALF_EXTENTS_M: [f64; 3] = [0.03, 0.006, 0.02];
/// Lever mass (kg): a light plastic lever.
pub const LEVER_MASS_KG: f64 = 0.03;
/// Dry friction torque of the valve axis (N m): a finger pushing with about 0.5 N at 4 cm
/// overcomes it, the lever stays where it is when nothing pushes it.
pub const VALVE_FRICTION_NM: f64 = 0.006;
/// The lever's rotation range (rad) either way from centre: the valve's end stops.
pub const VALVE_RANGE_RAD: f64 = 1.4;
/// Marker positions on the lever (lever frame): `lever_a` at the +x end, `lever_b` at the -x
/// end, on its top face.
pub const VALVE_MARKERS: [[f64; 3]; 2] = [[0.025, 0.0, 0.02], [-0.025, 0.0, 0.02]];

/// Bead block half extents (m): 2.2 cm square, 6 cm tall (a tall bead keeps contact with a
/// curling finger whose tip rises as it bends).
pub const BEAD_HALF_EXTENTS_M: [f64; 3] = [0.011, 0.011, 0.03];
/// Bead mass (kg).
pub const BEAD_MASS_KG: f64 = 0.02;
/// Dry friction force of a bead on its rod (N): well below a finger's push (about 1.5 N
/// blocked at 200 kPa), well above what a brushing contact gives, and enough that the bead
/// stops where the finger leaves it (at 0.06 N a half-inflated finger flicked it to the end
/// stop), so the push grows smoothly with the chamber pressure.
pub const BEAD_FRICTION_N: f64 = 0.2;
/// Bead travel between the end stops along the rod (+y), from its start (m): the far stop
/// 6 mm beyond the task's 8.4 cm, where a finger's full sweep leaves the pushed bead.
pub const BEAD_TRAVEL_M: [f64; 2] = [-0.005, 0.09];
/// Rod positions along x (m), bead order yellow, orange, red: the yellow bead in the middle,
/// the rods 3 cm apart, the finger pitch, so that each finger faces one bead.
pub const ROD_X_M: [f64; 3] = [0.0, -0.03, 0.03];

/// Bottle radius and half height (m): a 0.5 l plastic bottle.
pub const BOTTLE_RADIUS_M: f64 = 0.03;
/// Bottle half height (m).
pub const BOTTLE_HALF_HEIGHT_M: f64 = 0.09;
/// Bottle mass (kg): nearly empty.
pub const BOTTLE_MASS_KG: f64 = 0.1;
/// Friction coefficient of the objects' surfaces (plastic).
pub const OBJECT_FRICTION: f64 = 0.8;
/// Half extents (m) of the table as recorded for drawing: a 2 m square top, 10 cm thick,
/// its top at the bottle's base. The table's collider is the half-space z <= 0 (task frame,
/// through the bottle's base) under every placement: a bottle knocked onto its side rolls
/// without rolling resistance (rapier has none), and off a finite 1 m table it fell without
/// end, to several metres below the table by the end of the episode (see
/// tests/bottle_table.rs); a half-space also pushes back out whatever sinks into it, however
/// deep, where a box pushes out through its nearest face.
pub const TABLE_DRAWN_HALF_EXTENTS_M: [f64; 3] = [1.0, 1.0, 0.05];
/// Height (m) above the table the bottle's base must reach for success (the arm lifts 0.1 m).
pub const BOTTLE_SUCCESS_HEIGHT_M: f64 = 0.05;

/// The task's marker names in state order.
pub fn marker_names(task: Task) -> Vec<&'static str> {
    match task {
        Task::Valve => vec!["lever_a", "lever_b"],
        Task::Abacus => vec!["yellow", "orange", "red"],
        Task::Bottle => vec!["cap", "base"],
    }
}

/// The task's generalized object coordinates for kinematic demonstrations.
pub fn object_dofs(task: Task) -> Vec<&'static str> {
    match task {
        Task::Valve => vec!["angle_rad"],
        Task::Abacus => vec!["yellow_m", "orange_m", "red_m"],
        Task::Bottle => vec!["lift_m"],
    }
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn vec3(v: [f64; 3]) -> Vector {
    Vector::new(v[0] as f32, v[1] as f32, v[2] as f32)
}

/// Marker positions (task frame) with the object at `origin` and configuration `q` (the
/// task's `object_dofs`, already checked for length): valve lever turned by q[0] about +z
/// (anticlockwise from above); abacus beads moved q[i] along +y; bottle lifted by q[0].
pub fn markers_at(task: Task, origin: [f64; 3], q: &[f64]) -> Vec<[f64; 3]> {
    match task {
        Task::Valve => {
            let (s, c) = q[0].sin_cos();
            VALVE_MARKERS
                .iter()
                .map(|m| add(origin, [c * m[0] - s * m[1], s * m[0] + c * m[1], m[2]]))
                .collect()
        }
        Task::Abacus => ROD_X_M
            .iter()
            .zip(q)
            .map(|(&x, &d)| add(origin, [x, d, BEAD_HALF_EXTENTS_M[2]]))
            .collect(),
        Task::Bottle => vec![
            add(origin, [0.0, 0.0, 2.0 * BOTTLE_HALF_HEIGHT_M + q[0]]),
            add(origin, [0.0, 0.0, q[0]]),
        ],
    }
}

/// The success measures from marker positions (task frame) with the object placed at
/// `origin`: valve `rotation_deg`, the signed angle of lever_b -> lever_a about +z from its
/// start along +x; abacus `<bead>_cm`, each marker's displacement along its rod; bottle
/// `height_m`, the base's height above the table, and `success` = 1 when it is at least
/// `BOTTLE_SUCCESS_HEIGHT_M` with the bottle upright (cap above base by 80 % of its height).
pub fn measures_from_markers(task: Task, origin: [f64; 3], markers: &[[f64; 3]]) -> Measures {
    let mut m = Measures::new();
    match task {
        Task::Valve => {
            let (a, b) = (markers[0], markers[1]);
            let angle = (a[1] - b[1]).atan2(a[0] - b[0]);
            m.insert(Measure::RotationDeg, angle.to_degrees());
        }
        Task::Abacus => {
            // Marker order is yellow, orange, red, as Measure::of lists the beads.
            for (measure, p) in Measure::of(task).iter().zip(markers) {
                m.insert(*measure, 100.0 * (p[1] - origin[1]));
            }
        }
        Task::Bottle => {
            let (cap, base) = (markers[0], markers[1]);
            let height = base[2] - origin[2];
            let upright = cap[2] - base[2] > 0.8 * 2.0 * BOTTLE_HALF_HEIGHT_M;
            let success = height >= BOTTLE_SUCCESS_HEIGHT_M && upright;
            m.insert(Measure::HeightM, height);
            m.insert(Measure::Success, if success { 1.0 } else { 0.0 });
        }
    }
    m
}

/// A task's objects in a rapier world: the bodies to record and the markers (body, local
/// point) in state order.
#[derive(Debug, Clone)]
pub struct ObjectBodies {
    pub bodies: Vec<(RigidBodyHandle, RecordedBody)>,
    pub markers: Vec<(RigidBodyHandle, [f64; 3])>,
}

impl ObjectBodies {
    /// The markers' true positions (task frame).
    pub fn marker_positions(&self, world: &PhysicsWorld) -> Vec<[f64; 3]> {
        self.markers
            .iter()
            .map(|&(h, local)| {
                let p = world.bodies[h].position().transform_point(vec3(local));
                [p.x as f64, p.y as f64, p.z as f64]
            })
            .collect()
    }
}

fn object_collider(shape: ColliderBuilder, mass: f64) -> ColliderBuilder {
    shape
        .mass(mass as f32)
        .friction(OBJECT_FRICTION as f32)
        .collision_groups(InteractionGroups::new(
            OBJECT_GROUP,
            Group::ALL,
            Default::default(),
        ))
}

/// Builds the task's objects at `origin`: a fixed ground body there, then the task's object
/// bodies (the valve's lever and the abacus's beads jointed to the ground).
pub fn build(world: &mut PhysicsWorld, task: Task, origin: [f64; 3]) -> ObjectBodies {
    let ground = world.insert_body(RigidBodyBuilder::fixed().translation(vec3(origin)));
    match task {
        Task::Valve => build_valve(world, ground, origin),
        Task::Abacus => build_abacus(world, ground, origin),
        Task::Bottle => build_bottle(world, ground, origin),
    }
}

/// The valve: a lever on a revolute joint about z through `origin`, limited to ±the valve's
/// range, whose dry friction is a zero-velocity motor of at most the friction torque; its
/// markers at the lever's ends.
fn build_valve(
    world: &mut PhysicsWorld,
    ground: RigidBodyHandle,
    origin: [f64; 3],
) -> ObjectBodies {
    let [hx, hy, hz] = LEVER_HALF_EXTENTS_M;
    let lever = world.insert_body(
        RigidBodyBuilder::dynamic()
            .translation(vec3(origin))
            .can_sleep(false),
    );
    world.insert_collider(
        object_collider(
            ColliderBuilder::cuboid(hx as f32, hy as f32, hz as f32),
            LEVER_MASS_KG,
        ),
        Some(lever),
    );
    let range = VALVE_RANGE_RAD as f32;
    world.insert_impulse_joint(
        ground,
        lever,
        RevoluteJointBuilder::new(Vector::Z)
            .limits([-range, range])
            .motor_model(MotorModel::ForceBased)
            .motor_velocity(0.0, 1.0)
            .motor_max_force(VALVE_FRICTION_NM as f32),
    );
    ObjectBodies {
        bodies: vec![(
            lever,
            RecordedBody {
                name: "valve_lever".into(),
                role: BodyRole::Object,
                shape: BodyShape::Cuboid {
                    half_extents_m: LEVER_HALF_EXTENTS_M,
                    offset_m: [0.0; 3],
                },
            },
        )],
        markers: VALVE_MARKERS.iter().map(|&m| (lever, m)).collect(),
    }
}

/// The abacus: a bead per rod (yellow, orange, red) on a prismatic joint along y, limited to
/// the bead travel, whose dry friction is a zero-velocity motor of at most the friction
/// force; a marker on each bead's top.
fn build_abacus(
    world: &mut PhysicsWorld,
    ground: RigidBodyHandle,
    origin: [f64; 3],
) -> ObjectBodies {
    let [hx, hy, hz] = BEAD_HALF_EXTENTS_M;
    let mut bodies = Vec::new();
    let mut markers = Vec::new();
    for (name, &x) in ["yellow", "orange", "red"].iter().zip(&ROD_X_M) {
        let rod = [x, 0.0, 0.0];
        let bead = world.insert_body(
            RigidBodyBuilder::dynamic()
                .translation(vec3(add(origin, rod)))
                .can_sleep(false),
        );
        world.insert_collider(
            object_collider(
                ColliderBuilder::cuboid(hx as f32, hy as f32, hz as f32),
                BEAD_MASS_KG,
            ),
            Some(bead),
        );
        world.insert_impulse_joint(
            ground,
            bead,
            PrismaticJointBuilder::new(Vector::Y)
                .local_anchor1(vec3(rod))
                .limits([BEAD_TRAVEL_M[0] as f32, BEAD_TRAVEL_M[1] as f32])
                .motor_model(MotorModel::ForceBased)
                .motor_velocity(0.0, 10.0)
                .motor_max_force(BEAD_FRICTION_N as f32),
        );
        bodies.push((
            bead,
            RecordedBody {
                name: format!("bead_{name}"),
                role: BodyRole::Object,
                shape: BodyShape::Cuboid {
                    half_extents_m: BEAD_HALF_EXTENTS_M,
                    offset_m: [0.0; 3],
                },
            },
        ));
        markers.push((bead, [0.0, 0.0, hz]));
    }
    ObjectBodies { bodies, markers }
}

/// The bottle: the table as a half-space collider on the ground body, and a free upright
/// cylinder standing on it at `origin`; markers at the centres of its top and bottom.
fn build_bottle(
    world: &mut PhysicsWorld,
    ground: RigidBodyHandle,
    origin: [f64; 3],
) -> ObjectBodies {
    world.insert_collider(
        ColliderBuilder::new(SharedShape::halfspace(Vector::Z))
            .friction(OBJECT_FRICTION as f32)
            .collision_groups(InteractionGroups::new(
                ENVIRONMENT_GROUP,
                OBJECT_GROUP,
                Default::default(),
            )),
        Some(ground),
    );
    let h = BOTTLE_HALF_HEIGHT_M;
    let bottle = world.insert_body(
        RigidBodyBuilder::dynamic()
            .translation(vec3(add(origin, [0.0, 0.0, h])))
            .can_sleep(false),
    );
    world.insert_collider(
        object_collider(
            ColliderBuilder::cylinder(h as f32, BOTTLE_RADIUS_M as f32).rotation(Vector::new(
                std::f32::consts::FRAC_PI_2,
                0.0,
                0.0,
            )),
            BOTTLE_MASS_KG,
        ),
        Some(bottle),
    );
    ObjectBodies {
        bodies: vec![
            (
                ground,
                RecordedBody {
                    name: "table".into(),
                    role: BodyRole::Fixture,
                    shape: BodyShape::Cuboid {
                        half_extents_m: TABLE_DRAWN_HALF_EXTENTS_M,
                        offset_m: [0.0, 0.0, -TABLE_DRAWN_HALF_EXTENTS_M[2]],
                    },
                },
            ),
            (
                bottle,
                RecordedBody {
                    name: "bottle".into(),
                    role: BodyRole::Object,
                    shape: BodyShape::CylinderZ {
                        half_height_m: h,
                        radius_m: BOTTLE_RADIUS_M,
                        offset_m: [0.0; 3],
                    },
                },
            ),
        ],
        markers: vec![(bottle, [0.0, 0.0, h]), (bottle, [0.0, 0.0, -h])],
    }
}
