//! Rollouts are a function of (condition, policy, seed), serial or parallel; bad input is an
//! error with a clear message.

use hand_sim::scripted::{OpenLoop, Sequence};
use hand_sim::Measure;
use hand_sim::{HandParams, Scene, SimError, Task, CHAMBERS};
use lfd_core::{Environment, Policy};
use rayon::prelude::*;

struct RandomActions;

impl Policy for RandomActions {
    fn act(&self, _t: usize, state: &[f64], noise: &[f64], action: &mut [f64]) {
        for (i, (a, n)) in action.iter_mut().zip(noise).enumerate() {
            *a = 2.0 * n - 0.1 * state[i];
        }
    }
}

#[test]
fn same_seed_same_rollout_serial_and_parallel() {
    let scene = Scene::new(Task::Valve, HandParams::default()).unwrap();
    let jobs: Vec<(usize, u64)> = (0..4).flat_map(|c| [(c, 5), (c, 6)]).collect();
    let serial: Vec<_> = jobs
        .iter()
        .map(|&(c, s)| scene.rollout(c, &RandomActions, s).unwrap())
        .collect();
    let parallel: Vec<_> = jobs
        .par_iter()
        .map(|&(c, s)| scene.rollout(c, &RandomActions, s).unwrap())
        .collect();
    assert_eq!(serial, parallel);
    let again = scene.rollout(0, &RandomActions, 5).unwrap();
    assert_eq!(again, serial[0]);
    assert_ne!(serial[0].states(), serial[1].states(), "seeds differ");
}

#[test]
fn unknown_names_are_errors_listing_valid_ones() {
    let err = Task::from_name("door").unwrap_err();
    assert!(err.to_string().contains("valve, abacus, bottle"), "{err}");
    let scene = Scene::new(Task::Valve, HandParams::default()).unwrap();
    let err = scene.condition_index("nowhere").unwrap_err();
    assert!(
        err.to_string().contains("nowhere") && err.to_string().contains("train_cw"),
        "{err}"
    );
    assert!(scene.rollout(99, &RandomActions, 0).is_err());
    let err = Sequence::parse(Task::Abacus, "thumb").unwrap_err();
    assert!(err.to_string().contains("index, middle"), "{err}");
    assert_eq!(Task::from_name("bottle").unwrap().name(), "bottle");
}

#[test]
fn bad_actions_are_errors() {
    let err = OpenLoop::new(vec![vec![0.0; CHAMBERS - 1]]).unwrap_err();
    assert!(err.to_string().contains("expected 7 components"), "{err}");
    let err = OpenLoop::new(vec![vec![f64::NAN; CHAMBERS]]).unwrap_err();
    assert!(matches!(err, SimError::InvalidAction { .. }), "{err}");
    struct NanPolicy;
    impl Policy for NanPolicy {
        fn act(&self, t: usize, _: &[f64], _: &[f64], action: &mut [f64]) {
            if t == 3 {
                action[2] = f64::NAN;
            }
        }
    }
    let scene = Scene::new(Task::Abacus, HandParams::default()).unwrap();
    let err = scene.rollout(0, &NanPolicy, 0).unwrap_err();
    assert!(
        err.to_string().contains("time step 3") && err.to_string().contains("component 2"),
        "{err}"
    );
}

#[test]
fn invalid_params_are_errors_naming_the_field() {
    let p = HandParams {
        tip_stiffness_n_per_m: -1.0,
        ..HandParams::default()
    };
    let err = Scene::new(Task::Valve, p).unwrap_err();
    assert!(err.to_string().contains("tip_stiffness_n_per_m"), "{err}");
    let p = HandParams {
        supply_kpa: 90.0,
        ..HandParams::default()
    };
    let err = p.validate().unwrap_err();
    assert!(
        err.to_string().contains("supply_kpa") && err.to_string().contains("atmosphere"),
        "{err}"
    );
    let p = HandParams {
        physics_dt_s: 0.003,
        ..HandParams::default()
    };
    assert!(p.validate().is_err());
    assert!(HandParams::default().validate().is_ok());
}

#[test]
fn markers_at_follows_the_object_configuration() {
    let scene = Scene::new(Task::Valve, HandParams::default()).unwrap();
    let c = scene.condition_index("train_ccw").unwrap();
    let m0 = scene.markers_at(c, &[0.0]).unwrap();
    assert!((m0[0][0] - 0.025).abs() < 1e-12 && (m0[1][0] + 0.025).abs() < 1e-12);
    let m = scene.markers_at(c, &[std::f64::consts::FRAC_PI_2]).unwrap();
    assert!((m[0][1] - 0.025).abs() < 1e-12, "{m:?}");
    let e = scene.condition_index("train_elsewhere").unwrap();
    assert!((scene.markers_at(e, &[0.0]).unwrap()[0][0] - 0.065).abs() < 1e-12);
    assert!(scene.markers_at(c, &[0.0, 1.0]).is_err());
    assert!(scene.markers_at(c, &[f64::NAN]).is_err());
    // Measures read off a sample agree with the true ones up to mocap noise.
    let policy = OpenLoop::new(Sequence::ValveRing.actions()).unwrap();
    let cw = scene.condition_index("train_cw").unwrap();
    let (sample, truth) = scene.rollout_measured(cw, &policy, 4).unwrap();
    assert!(
        truth[&Measure::RotationDeg] < -20.0,
        "the sequence turns the lever: {truth:?}"
    );
    let seen = scene.measure(&sample).unwrap();
    assert!((seen[&Measure::RotationDeg] - truth[&Measure::RotationDeg]).abs() < 1.5);
    let abacus = Scene::new(Task::Abacus, HandParams::default()).unwrap();
    assert_eq!(abacus.object_dofs(), vec!["yellow_m", "orange_m", "red_m"]);
    let beads = abacus.markers_at(0, &[0.05, 0.0, 0.0]).unwrap();
    assert!((beads[0][1] - 0.05).abs() < 1e-12);
    // The abacus, not the hand, moves between placements: one mount, and the yellow rod
    // under the index (mount x - 0.045), the middle (-0.015) or the ring finger (+0.015).
    let placements = abacus.placements();
    assert!(placements.iter().all(|p| p.mount == placements[0].mount));
    assert_eq!(placements[0].mount[0], 0.0);
    for (name, yellow_x) in [
        ("yellow_at_index", -0.045),
        ("yellow_at_middle", -0.015),
        ("yellow_at_ring", 0.015),
    ] {
        let c = abacus.condition_index(name).unwrap();
        let beads = abacus.markers_at(c, &[0.0; 3]).unwrap();
        assert!((beads[0][0] - yellow_x).abs() < 1e-12, "{name}: {beads:?}");
        // Orange 3 cm in -x of yellow, red 3 cm in +x; all start at y = 0.
        assert!(
            (beads[1][0] - (yellow_x - 0.03)).abs() < 1e-12,
            "{name}: {beads:?}"
        );
        assert!(
            (beads[2][0] - (yellow_x + 0.03)).abs() < 1e-12,
            "{name}: {beads:?}"
        );
        assert!(beads.iter().all(|b| b[1] == 0.0), "{name}: {beads:?}");
    }
}
