//! The bottle never goes below the table top, however violently the chambers are driven:
//! seeded bang-bang commands (|u| = 6, a fresh sign per chamber and control step, as a
//! learned policy's saturated outputs give) at every bottle placement, with the bottle's
//! lowest point checked at every control step of the true (noise-free) recorded poses.
//! With the former 1 m square table 3 of these 60 runs ended metres below it: the knocked-over
//! bottle rolled off the table's edge and fell without end (it never sank through the top,
//! by at most 1 mm).

use hand_sim::objects::{BOTTLE_HALF_HEIGHT_M, BOTTLE_RADIUS_M};
use hand_sim::Measure;
use hand_sim::{HandParams, Scene, Task};
use lfd_core::{Environment, Policy};
use rayon::prelude::*;

/// Action magnitude of the bang-bang commands: sigmoid-saturated, the valve open for the
/// whole control period.
const BANG_BANG_MAGNITUDE: f64 = 6.0;
/// How far (m) the bottle's lowest point may sink below the table top: contact slop and
/// penetration before the solver pushes it back out.
const PENETRATION_TOLERANCE_M: f64 = 0.005;
/// Seeds per placement.
const SEEDS: u64 = 10;

/// u_t,c = +-6 with the sign of the environment's seeded standard-normal noise n_t,c.
struct BangBang;

impl Policy for BangBang {
    fn act(&self, _t: usize, _state: &[f64], noise: &[f64], action: &mut [f64]) {
        for (a, n) in action.iter_mut().zip(noise) {
            *a = BANG_BANG_MAGNITUDE * n.signum();
        }
    }
}

/// Height of the lowest point of a z-axis cylinder (half height h, radius r) with centre
/// height z and orientation quaternion q (x, y, z, w): z - h |a_z| - r sqrt(1 - a_z^2), a_z
/// the z component of the rotated axis, a_z = 1 - 2 (q_x^2 + q_y^2).
fn cylinder_lowest_z(centre_z: f64, q: [f64; 4]) -> f64 {
    let axis_z = 1.0 - 2.0 * (q[0] * q[0] + q[1] * q[1]);
    let axis_z = axis_z.clamp(-1.0, 1.0);
    centre_z
        - BOTTLE_HALF_HEIGHT_M * axis_z.abs()
        - BOTTLE_RADIUS_M * (1.0 - axis_z * axis_z).sqrt()
}

#[test]
fn bang_bang_commands_never_take_the_bottle_below_the_table_top() {
    let scene = Scene::new(Task::Bottle, HandParams::default()).unwrap();
    let runs: Vec<(usize, u64)> = (0..scene.conditions().len())
        .flat_map(|c| (0..SEEDS).map(move |s| (c, 1000 + s)))
        .collect();
    let failures: Vec<String> = runs
        .par_iter()
        .filter_map(|&(c, seed)| {
            let (_, recording, measures) = scene.rollout_recorded(c, &BangBang, seed).unwrap();
            let table_top = scene.placements()[c].object_origin[2];
            let bottle = recording
                .bodies
                .iter()
                .position(|b| b.name == "bottle")
                .unwrap();
            let (step, lowest, centre) = recording
                .frames
                .iter()
                .enumerate()
                .map(|(i, f)| {
                    let pose = &f.poses[bottle];
                    let low = cylinder_lowest_z(pose.translation_m[2], pose.rotation_xyzw);
                    (i, low - table_top, pose.translation_m)
                })
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            (lowest < -PENETRATION_TOLERANCE_M
                || measures[&Measure::HeightM] < -PENETRATION_TOLERANCE_M)
                .then(|| {
                    format!(
                        "{} seed {seed}: lowest point {lowest:.4} m at frame {step}, bottle centre \
                         at {centre:.3?}, final {:?}",
                        scene.placements()[c].name,
                        measures
                    )
                })
        })
        .collect();
    assert!(
        failures.is_empty(),
        "{} of {} runs went below the table top:\n{}",
        failures.len(),
        runs.len(),
        failures.join("\n")
    );
}
