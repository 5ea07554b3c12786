//! The RBO Hand 2 as rapier multibodies: four fingers of one bending actuator each and a thumb
//! of three actuators, each a pseudo-rigid-body chain of links on a kinematic anchor that the
//! mount carries. Every joint has a torsional spring and damper, and the chamber's gauge
//! pressure p bends it with the moment M = m_p p, realised as the spring's rest angle:
//! tau = -k (q - M / k) - c q' = M - k q - c q'.
//!
//! A hand that the arm lifts (the bottle scene) carries each chain on a prismatic lift joint
//! along +z whose stiff spring's rest position is the lift: rapier overwrites a kinematic
//! multibody root's target pose with its current pose at every step, so moving the anchors
//! would leave the chains behind, and teleporting them would give the links no velocity for
//! friction to carry a grasped object with.

use rapier3d::prelude::*;

use crate::params::HandParams;
use crate::pneumatics::Pneumatics;
use crate::recording::{BodyRole, BodyShape, RecordedBody};

/// Collision group of the hand's links and palm (they collide with objects only).
pub const HAND_GROUP: Group = Group::GROUP_1;
/// Collision group of the manipulated objects.
pub const OBJECT_GROUP: Group = Group::GROUP_2;
/// Collision group of static surroundings (the table).
pub const ENVIRONMENT_GROUP: Group = Group::GROUP_3;

/// Angular x, the free coordinate of a revolute multibody joint in rapier's spatial layout.
const REVOLUTE_DOF: usize = 3;
/// Linear x, the free coordinate of a prismatic multibody joint (along its axis).
const PRISMATIC_DOF: usize = 0;
/// Lift joint spring stiffness (N/m): a chain of 30 g and its share of a grasped 0.1 kg
/// bottle sag 0.2 mm; the spring is implicit, so stiffness does not limit the step.
const LIFT_STIFFNESS_N_PER_M: f64 = 5000.0;
/// Lift joint damping (N s/m): near critical for the chain's 50 g on the lift spring,
/// 2 sqrt(k m) = 32.
const LIFT_DAMPING_NS_PER_M: f64 = 30.0;
/// Mass of the body a lift joint carries (kg), standing for the arm's wrist bracket; only
/// its translation along z is free.
const LIFT_BODY_MASS_KG: f64 = 0.02;

/// One joint of an actuator chain: its handle, the chamber that bends it, its stiffness and
/// its bending moment per kPa.
#[derive(Debug, Clone)]
struct PressureJoint {
    handle: MultibodyJointHandle,
    chamber: usize,
    stiffness: f64,
    moment_per_kpa: f64,
}

/// A built hand: the kinematic palm and where it was built, the chains' lift joints (empty
/// for a hand that is not lifted), the links, and the pressure-driven joints.
#[derive(Debug, Clone)]
pub struct Hand {
    palm: RigidBodyHandle,
    built_mount: [f64; 3],
    lift_joints: Vec<MultibodyJointHandle>,
    links: Vec<RigidBodyHandle>,
    joints: Vec<PressureJoint>,
    bodies: Vec<(RigidBodyHandle, RecordedBody)>,
}

fn vec3(v: [f64; 3]) -> Vector {
    Vector::new(v[0] as f32, v[1] as f32, v[2] as f32)
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// One actuator chain to build: anchor offset from the mount, link lengths, and per joint
/// (axis, chamber, stiffness, moment per kPa).
struct ChainSpec {
    name: String,
    base: [f64; 3],
    lengths: Vec<f64>,
    joints: Vec<([f64; 3], usize, f64, f64)>,
}

/// The palm: a kinematic plate at the mount, above the finger bases and reaching across to
/// the thumb. Returns its body and how it is drawn.
fn insert_palm(
    world: &mut PhysicsWorld,
    params: &HandParams,
    mount: [f64; 3],
    groups: InteractionGroups,
) -> (RigidBodyHandle, RecordedBody) {
    let palm_half = [0.065, 0.065, 0.01];
    let palm_offset = [0.0, 0.045, 0.03];
    let palm = world.insert_body(
        RigidBodyBuilder::kinematic_position_based()
            .translation(vec3(mount))
            .can_sleep(false),
    );
    world.insert_collider(
        ColliderBuilder::cuboid(
            palm_half[0] as f32,
            palm_half[1] as f32,
            palm_half[2] as f32,
        )
        .translation(vec3(palm_offset))
        .collision_groups(groups)
        .friction(params.skin_friction as f32),
        Some(palm),
    );
    let drawn = RecordedBody {
        name: "palm".into(),
        role: BodyRole::Hand,
        shape: BodyShape::Cuboid {
            half_extents_m: palm_half,
            offset_m: palm_offset,
        },
    };
    (palm, drawn)
}

/// The hand's actuator chains, in build order: the four fingers (index to little, chambers
/// 0-3), each of `finger_links` equal links flexing about x with stiffness k(l, n) and moment
/// m_p(l), their bases `finger_spacing_m` apart along x about the mount; then the thumb, whose
/// first joint abducts about y (chamber 4, its stiffness scaled), whose second flexes about -x
/// (chamber 5) and the rest about -x (chamber 6), k and m_p taken over its flexing length.
fn chain_specs(params: &HandParams) -> Vec<ChainSpec> {
    let n = params.finger_links;
    let l = params.finger_length_m;
    let k_finger = params.joint_stiffness(l, n);
    let m_finger = params.moment_per_kpa(l);
    let finger_names = ["index", "middle", "ring", "little"];
    let mut specs = Vec::new();
    for (i, name) in finger_names.iter().enumerate() {
        let x = (i as f64 - 1.5) * params.finger_spacing_m;
        specs.push(ChainSpec {
            name: name.to_string(),
            base: [x, 0.0, 0.0],
            lengths: vec![l / n as f64; n],
            joints: vec![([1.0, 0.0, 0.0], i, k_finger, m_finger); n],
        });
    }
    let thumb = &params.thumb_link_lengths_m;
    let flex_len: f64 = thumb[1..].iter().sum();
    let flex_joints = thumb.len() - 1;
    let k_thumb = params.joint_stiffness(flex_len, flex_joints);
    let m_thumb = params.moment_per_kpa(flex_len);
    let mut thumb_joints = vec![(
        [0.0, 1.0, 0.0],
        4,
        k_thumb * params.thumb_abduction_stiffness_scale,
        m_thumb,
    )];
    thumb_joints.push(([-1.0, 0.0, 0.0], 5, k_thumb, m_thumb));
    for _ in 2..thumb.len() {
        thumb_joints.push(([-1.0, 0.0, 0.0], 6, k_thumb, m_thumb));
    }
    specs.push(ChainSpec {
        name: "thumb".into(),
        base: params.thumb_base_m,
        lengths: thumb.clone(),
        joints: thumb_joints,
    });
    specs
}

impl Hand {
    /// Builds the hand with its mount at `mount` (task frame, m): palm at the mount, finger
    /// bases along x at the mount, hanging down (-z) and bending towards +y; the thumb across
    /// the palm at `thumb_base_m`, bending towards -y, its abduction swinging it towards -x.
    /// With `liftable` every chain hangs from a prismatic lift joint (see `set_lift`).
    pub fn build(
        world: &mut PhysicsWorld,
        params: &HandParams,
        mount: [f64; 3],
        liftable: bool,
    ) -> Hand {
        let hand_groups = InteractionGroups::new(HAND_GROUP, OBJECT_GROUP, Default::default());
        let (palm, palm_body) = insert_palm(world, params, mount, hand_groups);
        let mut hand = Hand {
            palm,
            built_mount: mount,
            lift_joints: Vec::new(),
            links: Vec::new(),
            joints: Vec::new(),
            bodies: vec![(palm, palm_body)],
        };
        for spec in chain_specs(params) {
            hand.build_chain(world, params, mount, &spec, hand_groups, liftable);
        }
        hand
    }

    fn build_chain(
        &mut self,
        world: &mut PhysicsWorld,
        params: &HandParams,
        mount: [f64; 3],
        spec: &ChainSpec,
        groups: InteractionGroups,
        liftable: bool,
    ) {
        let r = params.finger_radius_m;
        let base = vec3(add(mount, spec.base));
        let anchor = world.insert_body(RigidBodyBuilder::fixed().translation(base));
        let mut parent = if liftable {
            self.insert_lift(world, anchor, base, r)
        } else {
            anchor
        };
        let mut parent_length = 0.0;
        let mut top = add(mount, spec.base);
        let lo = params.joint_limits_rad[0] as f32;
        let hi = params.joint_limits_rad[1] as f32;
        for (j, (&len, &(axis, chamber, stiffness, moment))) in
            spec.lengths.iter().zip(&spec.joints).enumerate()
        {
            let body = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .translation(vec3(top))
                    .can_sleep(false),
            );
            let half_height = (0.5 * len - r).max(0.1 * len);
            let offset = [0.0, 0.0, -0.5 * len];
            world.insert_collider(
                ColliderBuilder::capsule_z(half_height as f32, r as f32)
                    .translation(vec3(offset))
                    .density(params.link_density_kg_m3 as f32)
                    .friction(params.skin_friction as f32)
                    .collision_groups(groups),
                Some(body),
            );
            let joint = RevoluteJointBuilder::new(vec3(axis))
                .local_anchor1(Vector::new(0.0, 0.0, -(parent_length as f32)))
                .local_anchor2(Vector::ZERO)
                .limits([lo, hi]);
            if let Some(handle) = world.insert_multibody_joint(parent, body, joint) {
                self.joints.push(PressureJoint {
                    handle,
                    chamber,
                    stiffness,
                    moment_per_kpa: moment,
                });
            }
            self.links.push(body);
            self.bodies.push((
                body,
                RecordedBody {
                    name: format!("{}_{j}", spec.name),
                    role: BodyRole::Hand,
                    shape: BodyShape::CapsuleZ {
                        half_height_m: half_height,
                        radius_m: r,
                        offset_m: offset,
                    },
                },
            ));
            parent = body;
            parent_length = len;
            top[2] -= len;
        }
        self.damp_last_chain(world, params, liftable);
        self.set_springs(world, None);
        self.set_lift(world, 0.0);
    }

    /// Hangs a chain from a lift: a dynamic body at `base` (a ball of radius `r` and mass
    /// `LIFT_BODY_MASS_KG`) on a prismatic joint along z from the fixed `anchor`, which
    /// `set_lift` drives. Returns the lift body, the chain's new parent.
    fn insert_lift(
        &mut self,
        world: &mut PhysicsWorld,
        anchor: RigidBodyHandle,
        base: Vector,
        r: f64,
    ) -> RigidBodyHandle {
        let lift = world.insert_body(
            RigidBodyBuilder::dynamic()
                .translation(base)
                .additional_mass_properties(MassProperties::from_ball(
                    (LIFT_BODY_MASS_KG / (4.0 / 3.0 * std::f64::consts::PI * r * r * r)) as f32,
                    r as f32,
                ))
                .can_sleep(false),
        );
        if let Some(handle) =
            world.insert_multibody_joint(anchor, lift, PrismaticJointBuilder::new(Vector::Z))
        {
            self.lift_joints.push(handle);
        }
        lift
    }

    /// Sets the damping and armature of every coordinate of the multibody of the chain just
    /// built (the one holding the last joint), and the lift's damping when it has one.
    fn damp_last_chain(&self, world: &mut PhysicsWorld, params: &HandParams, liftable: bool) {
        if let Some((mb, _)) = self
            .joints
            .last()
            .and_then(|j| world.multibody_joints.get_mut(j.handle))
        {
            mb.damping_mut()
                .fill(params.joint_damping_nms_per_rad as f32);
            mb.armature_mut().fill(params.joint_armature_kg_m2 as f32);
            if liftable {
                // The multibody's root is fixed, so the lift is its first coordinate.
                mb.damping_mut()[PRISMATIC_DOF] = LIFT_DAMPING_NS_PER_M as f32;
            }
        }
    }

    /// Sets every joint's spring to stiffness k and rest angle M / k, M = m_p p_gauge of its
    /// chamber (zero pressure when `pneumatics` is None).
    fn set_springs(&self, world: &mut PhysicsWorld, pneumatics: Option<&Pneumatics>) {
        for j in &self.joints {
            let gauge = pneumatics.map_or(0.0, |p| p.gauge_kpa(j.chamber));
            let rest = j.moment_per_kpa * gauge / j.stiffness;
            if let Some((mb, link)) = world.multibody_joints.get_mut(j.handle) {
                if let Some(link) = mb.link_mut(link) {
                    link.joint
                        .set_spring(REVOLUTE_DOF, j.stiffness as f32, rest as f32);
                }
            }
        }
    }

    /// Applies the chambers' current pressures as bending moments.
    pub fn apply_pressures(&self, world: &mut PhysicsWorld, pneumatics: &Pneumatics) {
        self.set_springs(world, Some(pneumatics));
    }

    /// Lifts the hand by `lift_m` (m) above where it was built: the palm reaches it by the
    /// end of the next physics step, the chains follow on their lift springs (rest position
    /// `lift_m`). Only a hand built `liftable` carries its chains along.
    pub fn set_lift(&self, world: &mut PhysicsWorld, lift_m: f64) {
        if let Some(b) = world.bodies.get_mut(self.palm) {
            b.set_next_kinematic_translation(vec3(add(self.built_mount, [0.0, 0.0, lift_m])));
        }
        for &h in &self.lift_joints {
            if let Some((mb, link)) = world.multibody_joints.get_mut(h) {
                if let Some(link) = mb.link_mut(link) {
                    link.joint.set_spring(
                        PRISMATIC_DOF,
                        LIFT_STIFFNESS_N_PER_M as f32,
                        lift_m as f32,
                    );
                }
            }
        }
    }

    /// Joint angles (rad) of the chain of `chamber`'s joints, base to tip.
    pub fn joint_angles(&self, world: &PhysicsWorld, chamber: usize) -> Vec<f64> {
        self.joints
            .iter()
            .filter(|j| j.chamber == chamber)
            .filter_map(|j| {
                let (mb, link) = world.multibody_joints.get(j.handle)?;
                Some(mb.link(link)?.joint.coords()[REVOLUTE_DOF] as f64)
            })
            .collect()
    }

    /// The hand's bodies with their recording names and shapes, palm first.
    pub fn bodies(&self) -> &[(RigidBodyHandle, RecordedBody)] {
        &self.bodies
    }

    /// The dynamic links.
    pub fn links(&self) -> &[RigidBodyHandle] {
        &self.links
    }
}
