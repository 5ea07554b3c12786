//! Physical behaviour of the simulated hand and objects.

use hand_sim::scripted::{OpenLoop, Sequence, OPEN};
use hand_sim::Measure;
use hand_sim::{HandParams, Scene, Task, CHAMBERS};
use lfd_core::{BlockKind, Environment, Policy};

fn constant(action: [f64; CHAMBERS], steps: usize) -> OpenLoop {
    OpenLoop::new(vec![action.to_vec(); steps]).unwrap()
}

fn only(chamber: usize, value: f64) -> [f64; CHAMBERS] {
    let mut a = [0.0; CHAMBERS];
    a[chamber] = value;
    a
}

/// Short inflation pulses raise the index pressure step by step, then the deflation valve
/// empties it.
#[test]
fn finger_bends_monotonically_with_pressure_and_returns_when_deflated() {
    // At test_a the index finger is beyond the lever's end and moves freely.
    let scene = Scene::new(Task::Valve, HandParams::default()).unwrap();
    let c = scene.condition_index("test_a").unwrap();
    let mut seq = vec![only(0, 0.6).to_vec(); 6];
    seq.extend(vec![only(0, -OPEN).to_vec(); 8]);
    let policy = OpenLoop::new(seq).unwrap();
    let trace = scene.probe_joint_angles(c, &policy, 0, 14).unwrap();
    let bend = |angles: &Vec<f64>| angles.iter().sum::<f64>();
    let mut last = (0.0, 0.0);
    for (angles, p) in &trace[..6] {
        assert!(
            *p > last.1,
            "pressure rises while inflating: {p} after {}",
            last.1
        );
        assert!(
            bend(angles) > last.0,
            "bend grows with pressure: {angles:?}"
        );
        last = (bend(angles), *p);
    }
    assert!(
        last.0 > 0.5,
        "a finger at {} kPa bends {} rad",
        last.1,
        last.0
    );
    let (angles, p) = trace.last().unwrap();
    assert!(*p < 5.0, "deflated to {p} kPa");
    assert!(bend(angles).abs() < 0.05, "straight again: {angles:?}");
}

#[test]
fn pressure_stays_within_atmosphere_and_supply() {
    let params = HandParams::default();
    let scene = Scene::new(Task::Valve, params.clone()).unwrap();
    let policy = RandomActions(4.0);
    let (_, recording, _) = scene.rollout_recorded(0, &policy, 7).unwrap();
    let supply_gauge = params.supply_kpa - params.atmosphere_kpa;
    let mut max_seen: f64 = 0.0;
    for frame in &recording.frames {
        for &p in &frame.gauge_pressures_kpa {
            assert!((0.0..=supply_gauge).contains(&p), "{p} kPa gauge");
            max_seen = max_seen.max(p);
        }
    }
    assert!(
        max_seen > 0.5 * supply_gauge,
        "random valves do fill: {max_seen}"
    );
}

/// Random valve commands: u = scale * n.
struct RandomActions(f64);

impl Policy for RandomActions {
    fn act(&self, _t: usize, _state: &[f64], noise: &[f64], action: &mut [f64]) {
        for (a, n) in action.iter_mut().zip(noise) {
            *a = self.0 * n;
        }
    }
}

#[test]
fn blocked_finger_bends_around_the_object() {
    // At test_b the ring and little fingers press the lever at x = -0.015 and +0.015: their
    // torques cancel, the lever stays, and both are blocked. At test_d the ring finger is
    // beyond the lever's end and bends freely.
    let scene = Scene::new(Task::Valve, HandParams::default()).unwrap();
    let blocked = scene.condition_index("test_b").unwrap();
    let free = scene.condition_index("test_d").unwrap();
    let mut action = [0.0; CHAMBERS];
    action[2] = OPEN;
    action[3] = OPEN;
    let policy = constant(action, 12);
    let free_angles = scene.probe_joint_angles(free, &policy, 2, 12).unwrap();
    let blocked_angles = scene.probe_joint_angles(blocked, &policy, 2, 12).unwrap();
    let (free_angles, blocked_angles) = (&free_angles[11].0, &blocked_angles[11].0);
    let n = free_angles.len();
    let total = |a: &Vec<f64>| a.iter().sum::<f64>();
    // The contact holds the finger back overall ...
    assert!(
        total(blocked_angles) < total(free_angles) - 0.1,
        "blocked {blocked_angles:?} vs free {free_angles:?}"
    );
    // ... while the joints beyond the contact still bend: a soft finger wraps, it neither
    // stops dead nor passes through.
    assert!(
        blocked_angles[n - 1] > 0.3,
        "distal joint bends: {blocked_angles:?}"
    );
    assert!(
        blocked_angles[0] < free_angles[0],
        "base joint is held back: {blocked_angles:?}"
    );
}

#[test]
fn valve_turns_when_pushed_and_stays_when_not() {
    let scene = Scene::new(Task::Valve, HandParams::default()).unwrap();
    // At train_cw the ring finger presses the lever 3 cm on the clockwise side of its axis.
    let c = scene.condition_index("train_cw").unwrap();
    let push = Sequence::ValveRing.policy().unwrap();
    let (_, pushed) = scene.rollout_measured(c, &push, 1).unwrap();
    let turned = -pushed[&Measure::RotationDeg];
    assert!(turned > 20.0, "{pushed:?}");
    let idle = constant([0.0; CHAMBERS], 25);
    let (_, still) = scene.rollout_measured(c, &idle, 1).unwrap();
    assert!(still[&Measure::RotationDeg].abs() < 0.5, "{still:?}");
    // Pushed and then released: the lever keeps its angle (friction holds it).
    let mut seq = push.actions().to_vec();
    for a in seq.iter_mut().skip(12) {
        *a = vec![-OPEN; CHAMBERS];
    }
    let (_, released) = scene
        .rollout_measured(c, &OpenLoop::new(seq).unwrap(), 1)
        .unwrap();
    assert!(
        (released[&Measure::RotationDeg] - pushed[&Measure::RotationDeg]).abs() < 0.5 * turned,
        "{released:?} vs {pushed:?}"
    );
    assert!(-released[&Measure::RotationDeg] > 15.0, "{released:?}");
}

#[test]
fn beads_move_only_when_pushed() {
    let scene = Scene::new(Task::Abacus, HandParams::default()).unwrap();
    let c = scene.condition_index("yellow_at_index").unwrap();
    let idle = constant([0.0; CHAMBERS], 25);
    let (_, still) = scene.rollout_measured(c, &idle, 3).unwrap();
    for (k, v) in &still {
        assert!(v.abs() < 0.1, "{k} moved {v} cm untouched");
    }
    let push = Sequence::AbacusIndex.policy().unwrap();
    let (_, pushed) = scene.rollout_measured(c, &push, 3).unwrap();
    assert!(pushed[&Measure::YellowCm] > 3.0, "{pushed:?}");
    assert!(
        pushed[&Measure::OrangeCm].abs() < 0.1 && pushed[&Measure::RedCm].abs() < 0.1,
        "{pushed:?}"
    );
}

#[test]
fn bottle_falls_when_not_held() {
    let scene = Scene::new(Task::Bottle, HandParams::default()).unwrap();
    let c = scene.condition_index("train_centre").unwrap();
    let idle = constant([0.0; CHAMBERS], 60);
    let (sample, recording, measures) = scene.rollout_recorded(c, &idle, 2).unwrap();
    assert_eq!(measures[&Measure::Success], 0.0, "{measures:?}");
    assert!(measures[&Measure::HeightM] < 0.01, "{measures:?}");
    // The hand itself was lifted: the mount block of the state rises by the lift.
    let mount = scene.layout().block(BlockKind::Mount).unwrap();
    let z0 = sample.state(0)[mount.start + 2];
    let z1 = sample.state(sample.horizon() - 1)[mount.start + 2];
    assert!(z1 - z0 > 0.09, "mount rose {}", z1 - z0);
    let palm0 = recording.frames[0].poses[0].translation_m[2];
    let palm1 = recording.frames.last().unwrap().poses[0].translation_m[2];
    assert!(palm1 - palm0 > 0.09, "palm rose {}", palm1 - palm0);
    // The fingers and the thumb are carried up with the palm, not left behind.
    for tip in ["index_4", "little_4", "thumb_3"] {
        let i = recording.bodies.iter().position(|b| b.name == tip).unwrap();
        let z0 = recording.frames[0].poses[i].translation_m[2];
        let z1 = recording.frames.last().unwrap().poses[i].translation_m[2];
        assert!((z1 - z0 - 0.1).abs() < 0.01, "{tip} rose {}", z1 - z0);
    }
}

#[test]
fn no_nan_over_long_random_rollouts_in_every_scene() {
    for task in Task::ALL {
        let scene = Scene::new(task, HandParams::default()).unwrap();
        for c in 0..scene.conditions().len() {
            let sample = scene
                .rollout(c, &RandomActions(3.0), 100 + c as u64)
                .unwrap_or_else(|e| panic!("{task} condition {c}: {e}"));
            assert!(sample.states().iter().all(|v| v.is_finite()));
            for v in sample.states() {
                assert!(
                    v.abs() < 50.0,
                    "{task} condition {c}: state entry {v} not O(1)"
                );
            }
        }
    }
}
