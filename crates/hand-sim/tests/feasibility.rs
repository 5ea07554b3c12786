//! The scenes make the paper's claims testable: scripted open-loop sequences that do the job
//! at one placement and visibly fail at another, measured by the task's success measure.

use hand_sim::scripted::{open_loop_policy, sequence_names};
use hand_sim::{HandParams, Scene, Task};

fn measure(task: Task, placement: &str, sequence: &str) -> hand_sim::Measures {
    let scene = Scene::new(task, HandParams::default()).unwrap();
    let c = scene.condition_index(placement).unwrap();
    let policy = open_loop_policy(task, sequence).unwrap();
    scene.rollout_measured(c, &policy, 11).unwrap().1
}

#[test]
fn valve_open_loop_works_at_its_placement_and_fails_where_fingers_straddle_the_axis() {
    let designed = measure(Task::Valve, "train_ccw", "ring_little");
    assert!(designed["rotation_deg"] > 20.0, "{designed:?}");
    let straddling = measure(Task::Valve, "test_b", "ring_little");
    assert!(straddling["rotation_deg"].abs() < 10.0, "{straddling:?}");
    let beyond = measure(Task::Valve, "test_d", "ring_little");
    assert!(beyond["rotation_deg"].abs() < 10.0, "{beyond:?}");
    // Each test placement has fingers that can turn the lever at least 20 degrees.
    for (placement, seq) in [
        ("test_a", "ring_little"),
        ("test_b", "index_middle"),
        ("test_c", "ring_little"),
        ("test_d", "index_middle"),
    ] {
        let m = measure(Task::Valve, placement, seq);
        assert!(m["rotation_deg"].abs() > 20.0, "{placement} {seq}: {m:?}");
    }
}

#[test]
fn valve_training_placements_allow_only_one_direction() {
    // train_cw turns clockwise whichever fingers press; train_ccw anticlockwise.
    for seq in sequence_names(Task::Valve) {
        let cw = measure(Task::Valve, "train_cw", seq);
        assert!(cw["rotation_deg"] < -20.0, "train_cw {seq}: {cw:?}");
        let ccw = measure(Task::Valve, "train_ccw", seq);
        assert!(ccw["rotation_deg"] > 20.0, "train_ccw {seq}: {ccw:?}");
    }
}

#[test]
fn abacus_sequences_aim_at_different_fingers() {
    let index_here = measure(Task::Abacus, "yellow_at_index", "index");
    assert!(index_here["yellow_cm"] > 4.0, "{index_here:?}");
    assert!(index_here["orange_cm"].abs() < 1.5 && index_here["red_cm"].abs() < 1.5);
    // At yellow_at_middle the index faces the orange bead: the wrong bead moves.
    let index_there = measure(Task::Abacus, "yellow_at_middle", "index");
    assert!(index_there["yellow_cm"].abs() < 1.0, "{index_there:?}");
    assert!(index_there["orange_cm"] > 3.0, "{index_there:?}");
    let middle_here = measure(Task::Abacus, "yellow_at_middle", "middle");
    assert!(middle_here["yellow_cm"] > 4.0, "{middle_here:?}");
    let middle_there = measure(Task::Abacus, "yellow_at_ring", "middle");
    assert!(middle_there["yellow_cm"].abs() < 1.0, "{middle_there:?}");
}
