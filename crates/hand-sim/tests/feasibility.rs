//! The scenes make the paper's claims testable: scripted open-loop sequences that do the job
//! at one placement and visibly fail at another, measured by the task's success measure.

use hand_sim::scripted::Sequence;
use hand_sim::Measure;
use hand_sim::{HandParams, Scene, Task};
use lfd_core::Environment;

fn measure(task: Task, placement: &str, sequence: &str) -> hand_sim::Measures {
    let scene = Scene::new(task, HandParams::default()).unwrap();
    let c = scene.condition_index(placement).unwrap();
    let policy = Sequence::parse(task, sequence).unwrap().policy().unwrap();
    scene.rollout_measured(c, &policy, 11).unwrap().1
}

/// Inflate the given finger chambers (0 index .. 3 little) fully for 2 s and hold, as the
/// scripted valve sequences do, and return the signed rotation (degrees) at `placement`.
fn valve_rotation(scene: &Scene, placement: &str, fingers: &[usize], seed: u64) -> f64 {
    let actions = (0..hand_sim::scene::horizon(Task::Valve))
        .map(|t| {
            let mut a = vec![0.0; hand_sim::CHAMBERS];
            if t < 10 {
                for &f in fingers {
                    a[f] = hand_sim::scripted::OPEN;
                }
            }
            a
        })
        .collect();
    let policy = hand_sim::OpenLoop::new(actions).unwrap();
    let c = scene.condition_index(placement).unwrap();
    scene.rollout_measured(c, &policy, seed).unwrap().1[&Measure::RotationDeg]
}

#[test]
fn valve_open_loop_works_at_its_placement_and_fails_where_its_fingers_miss_the_lever() {
    let designed = measure(Task::Valve, "train_cw", "ring");
    assert!(designed[&Measure::RotationDeg] < -20.0, "{designed:?}");
    let beyond = measure(Task::Valve, "test_d", "ring");
    assert!(beyond[&Measure::RotationDeg].abs() < 10.0, "{beyond:?}");
    let designed = measure(Task::Valve, "train_ccw", "middle");
    assert!(designed[&Measure::RotationDeg] > 20.0, "{designed:?}");
    let beyond = measure(Task::Valve, "test_a", "middle");
    assert!(beyond[&Measure::RotationDeg].abs() < 10.0, "{beyond:?}");
    // Each test placement has a finger that turns the lever at least 20 degrees.
    let scene = Scene::new(Task::Valve, HandParams::default()).unwrap();
    for (placement, finger) in [("test_a", 2), ("test_b", 1), ("test_c", 2), ("test_d", 1)] {
        let r = valve_rotation(&scene, placement, &[finger], 11);
        assert!(r.abs() > 20.0, "{placement} finger {finger}: {r}");
    }
    // So does each validation placement: a failure there is the policy's, not the scene's.
    for (placement, finger) in [
        ("val_a", 2),
        ("val_b", 1),
        ("val_c", 1),
        ("val_d", 0),
        ("val_e", 0),
        ("val_f", 1),
    ] {
        let r = valve_rotation(&scene, placement, &[finger], 11);
        assert!(r.abs() > 20.0, "{placement} finger {finger}: {r}");
    }
}

/// The thumb never reaches the lever: its three chambers, inflated open loop alone or
/// together, leave the lever where it is from every valve placement. Its base
/// (`HandParams::thumb_base_m`, mount + (-0.04, 0.095, 0.02) m) sits 7.2 cm from the lever's
/// axis across the lever (y) and 11.5 cm above the lever's top, farther than the thumb's
/// 8.2 cm of links reach, so only the four fingers can turn the valve here (in the paper the
/// thumb turned it at one position "as the fingers are blocked").
#[test]
fn the_thumb_does_not_reach_the_valve_lever_from_any_placement() {
    let scene = Scene::new(Task::Valve, HandParams::default()).unwrap();
    for mask in 1..8usize {
        let thumb: Vec<usize> = (0..3)
            .filter(|i| mask & (1 << i) != 0)
            .map(|i| 4 + i)
            .collect();
        for c in scene.conditions() {
            let r = valve_rotation(&scene, &c.name, &thumb, 11);
            assert!(r.abs() < 1.0, "thumb chambers {thumb:?} at {}: {r}", c.name);
        }
    }
}

#[test]
fn valve_training_placements_allow_only_one_direction() {
    // Whichever fingers press, train_cw turns the lever clockwise or not at all, train_ccw
    // anticlockwise or not at all.
    let scene = Scene::new(Task::Valve, HandParams::default()).unwrap();
    for mask in 1..16usize {
        let fingers: Vec<usize> = (0..4).filter(|f| mask & (1 << f) != 0).collect();
        let cw = valve_rotation(&scene, "train_cw", &fingers, 11);
        assert!(cw < 2.0, "train_cw {fingers:?}: {cw}");
        let ccw = valve_rotation(&scene, "train_ccw", &fingers, 11);
        assert!(ccw > -2.0, "train_ccw {fingers:?}: {ccw}");
    }
}

/// The paper's valve: "varying wrist positions along the lever require different finger
/// motions to rotate it". No set of finger chambers, inflated open loop, turns the lever at
/// least 20 degrees from every valve placement.
#[test]
fn no_finger_motion_turns_the_valve_from_every_placement() {
    let scene = Scene::new(Task::Valve, HandParams::default()).unwrap();
    let placements: Vec<String> = scene.conditions().iter().map(|c| c.name.clone()).collect();
    for mask in 1..16usize {
        let fingers: Vec<usize> = (0..4).filter(|f| mask & (1 << f) != 0).collect();
        let fails_at = placements
            .iter()
            .find(|p| valve_rotation(&scene, p, &fingers, 11).abs() < 20.0);
        assert!(
            fails_at.is_some(),
            "fingers {fingers:?} turn the lever everywhere"
        );
    }
}

#[test]
fn abacus_sequences_aim_at_different_fingers() {
    let pushes_only_yellow = |m: &hand_sim::Measures| {
        m[&Measure::YellowCm] >= 7.0
            && m[&Measure::OrangeCm].abs() < 1.5
            && m[&Measure::RedCm].abs() < 1.5
    };
    let index_here = measure(Task::Abacus, "yellow_at_index", "index");
    assert!(pushes_only_yellow(&index_here), "{index_here:?}");
    // At yellow_at_middle the index faces the orange bead: the wrong bead moves.
    let index_there = measure(Task::Abacus, "yellow_at_middle", "index");
    assert!(
        index_there[&Measure::YellowCm].abs() < 1.0,
        "{index_there:?}"
    );
    assert!(index_there[&Measure::OrangeCm] > 3.0, "{index_there:?}");
    let middle_here = measure(Task::Abacus, "yellow_at_middle", "middle");
    assert!(pushes_only_yellow(&middle_here), "{middle_here:?}");
    let middle_there = measure(Task::Abacus, "yellow_at_ring", "middle");
    assert!(
        middle_there[&Measure::YellowCm].abs() < 1.0,
        "{middle_there:?}"
    );
    assert!(!pushes_only_yellow(&measure(
        Task::Abacus,
        "yellow_at_index",
        "middle"
    )));
}

#[test]
fn abacus_yellow_bead_can_be_pushed_far_enough_at_every_placement() {
    // The finger facing the yellow bead, inflated for 2.4 s and held, sweeps it at least
    // 7 cm (the task asks 8.4 cm) and leaves the other beads.
    let scene = Scene::new(Task::Abacus, HandParams::default()).unwrap();
    for (placement, finger) in [
        ("yellow_at_index", 0),
        ("yellow_at_middle", 1),
        ("yellow_at_ring", 2),
    ] {
        let actions = (0..25)
            .map(|t| {
                let mut a = vec![0.0; hand_sim::CHAMBERS];
                if t < 12 {
                    a[finger] = hand_sim::scripted::OPEN;
                }
                a
            })
            .collect();
        let policy = hand_sim::OpenLoop::new(actions).unwrap();
        let c = scene.condition_index(placement).unwrap();
        for seed in 0..3 {
            let m = scene.rollout_measured(c, &policy, seed).unwrap().1;
            assert!(
                m[&Measure::YellowCm] >= 7.0,
                "{placement} seed {seed}: {m:?}"
            );
            assert!(
                m[&Measure::OrangeCm].abs() < 1.5 && m[&Measure::RedCm].abs() < 1.5,
                "{placement} seed {seed}: {m:?}"
            );
        }
    }
}

#[test]
fn bottle_grasp_holds_through_the_lift_at_the_centre_and_misses_the_offset_bottle() {
    let scene = Scene::new(Task::Bottle, HandParams::default()).unwrap();
    let policy = Sequence::BottleGrasp.policy().unwrap();
    let successes = |placement: &str| -> (usize, Vec<f64>) {
        let c = scene.condition_index(placement).unwrap();
        let mut heights = Vec::new();
        let mut n = 0;
        for seed in 0..5 {
            let m = scene.rollout_measured(c, &policy, seed).unwrap().1;
            if m[&Measure::Success] == 1.0 {
                n += 1;
                // Held at the arm's final height: the base rose by about the 0.1 m lift.
                assert!(
                    (m[&Measure::HeightM] - 0.1).abs() < 0.03,
                    "{placement}: {m:?}"
                );
            }
            heights.push(m[&Measure::HeightM]);
        }
        (n, heights)
    };
    let (held, heights) = successes("train_centre");
    assert!(held >= 4, "train_centre held {held}/5: {heights:?}");
    // Beside the little finger the closing hand knocks the bottle over.
    let (held, heights) = successes("train_offset");
    assert_eq!(held, 0, "train_offset held {held}/5: {heights:?}");
    assert!(heights.iter().all(|&h| h < 0.04), "{heights:?}");
}

#[test]
fn abacus_push_grows_with_the_inflation() {
    // One control step of partial inflation, then hold: the bead stops where the finger
    // leaves it, so a longer valve opening pushes it further (smooth dynamics to learn).
    let scene = Scene::new(Task::Abacus, HandParams::default()).unwrap();
    let c = scene.condition_index("yellow_at_index").unwrap();
    let push = |action: f64| {
        let mut actions = vec![vec![0.0; hand_sim::CHAMBERS]; 25];
        actions[0][0] = action;
        let policy = hand_sim::OpenLoop::new(actions).unwrap();
        scene.rollout_measured(c, &policy, 5).unwrap().1[&Measure::YellowCm]
    };
    let (short, long) = (push(0.4), push(1.0));
    assert!(short > 1.0, "short push {short} cm");
    assert!(
        long > short + 1.0,
        "long push {long} cm vs short {short} cm"
    );
    assert!(
        long < 8.9,
        "a partial inflation reached the end stop: {long} cm"
    );
}
