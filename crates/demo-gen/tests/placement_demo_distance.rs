//! Demonstration selection has something to select on the abacus: the abacus itself stands at
//! each placement, so a rollout's markers at placement i are nearest to the demonstration
//! recorded at placement i. The distance is the mean over steps and markers of the squared
//! distance between the rollout's (noisy) marker positions and the shipped demonstration's,
//!
//! ```text
//! D(i, j) = 1/(T M) Σ_t Σ_m |x_tm(rollout at placement i) - μ_tm(demonstration j)|²
//! ```
//!
//! reported as the RMS distance sqrt(D) in cm.

use std::path::PathBuf;

use hand_sim::{HandParams, Measure, OpenLoop, Scene, Task, CHAMBERS};
use lfd_core::{BlockKind, Demo, Environment, Policy, Sample};

/// The placements and their demonstrations, in the same order (demo j recorded at placement j).
const PLACEMENTS: [&str; 3] = ["yellow_at_index", "yellow_at_middle", "yellow_at_ring"];

fn shipped_demo(name: &str) -> Demo {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../demos/abacus")
        .join(format!("{name}.json"));
    mocap::read_demo(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// D(i, j) of the module doc in m² between a sample's marker positions and a demonstration.
fn mean_squared_marker_distance(scene: &Scene, sample: &Sample, demo: &Demo) -> f64 {
    let block = scene.layout().block(BlockKind::MarkerPositions).unwrap();
    assert_eq!(sample.horizon(), demo.horizon());
    let mut sum = 0.0;
    let mut count = 0;
    for (t, demo_markers) in demo.positions.iter().enumerate() {
        let markers = &sample.state(t)[block.clone()];
        for (m, want) in demo_markers.iter().enumerate() {
            sum += (0..3)
                .map(|k| (markers[3 * m + k] - want[k]).powi(2))
                .sum::<f64>();
            count += 1;
        }
    }
    sum / count as f64
}

/// The table D(i, j) (RMS, cm) for `policy_at(i)` rolled out once at each placement i.
fn distance_table(policy_at: impl Fn(usize) -> OpenLoop, label: &str) -> [[f64; 3]; 3] {
    let scene = Scene::new(Task::Abacus, HandParams::default()).unwrap();
    let demos: Vec<Demo> = PLACEMENTS.iter().map(|p| shipped_demo(p)).collect();
    let mut table = [[0.0; 3]; 3];
    eprintln!("{label}: RMS marker distance (cm), rows placements, columns demonstrations");
    for (i, placement) in PLACEMENTS.iter().enumerate() {
        let c = scene.condition_index(placement).unwrap();
        let policy = policy_at(i);
        let (sample, measures) = scene
            .rollout_measured(c, &policy as &dyn Policy, 11)
            .unwrap();
        for (j, demo) in demos.iter().enumerate() {
            table[i][j] = 100.0 * mean_squared_marker_distance(&scene, &sample, demo).sqrt();
        }
        eprintln!(
            "  {placement:>16}: {:6.2} {:6.2} {:6.2}   (yellow {:.1}, orange {:.1}, red {:.1} cm)",
            table[i][0],
            table[i][1],
            table[i][2],
            measures[&Measure::YellowCm],
            measures[&Measure::OrangeCm],
            measures[&Measure::RedCm]
        );
    }
    table
}

/// Inflates `finger`'s chamber for 2.4 s and holds: the facing finger's push.
fn push_with(finger: usize) -> OpenLoop {
    let actions = (0..25)
        .map(|t| {
            let mut a = vec![0.0; CHAMBERS];
            if t < 12 {
                a[finger] = hand_sim::scripted::OPEN;
            }
            a
        })
        .collect();
    OpenLoop::new(actions).unwrap()
}

/// The abacus stands 3 cm further along x at each next placement, and every marker of
/// demonstration j is shifted by Δx = 0.03 (j - i) m from demonstration i's, so
/// D(i, j) = D(i, i) + Δx² + 2 Δx e_x, with e_x the rollout's mean x error against its own
/// demonstration (noise and sideways bead play, sub-millimetre): the own demonstration is
/// nearest by about Δx². Asserts D(i, j) - D(i, i) > Δx² / 2 for every j ≠ i.
fn assert_own_demo_nearest(table: &[[f64; 3]; 3], label: &str) {
    for (i, row) in table.iter().enumerate() {
        for (j, &d) in row.iter().enumerate() {
            let shift_cm = 3.0 * (j as f64 - i as f64);
            if j != i {
                assert!(
                    d * d - row[i] * row[i] > 0.5 * shift_cm * shift_cm,
                    "{label}: placement {} is {:.2} cm from its own demonstration and {d:.2} cm \
                     from {}'s: {table:?}",
                    PLACEMENTS[i],
                    row[i],
                    PLACEMENTS[j]
                );
            }
        }
    }
}

#[test]
fn each_placement_is_nearest_to_its_own_demonstration() {
    // The finger facing the yellow bead pushes it (index, middle, ring finger).
    let pushed = distance_table(push_with, "facing finger pushes");
    assert_own_demo_nearest(&pushed, "facing finger pushes");
    // With one command for all placements the object's place alone still decides, even where
    // the index pushes the wrong (orange) bead at yellow_at_middle.
    let idle = distance_table(
        |_| OpenLoop::new(vec![vec![0.0; CHAMBERS]]).unwrap(),
        "idle",
    );
    assert_own_demo_nearest(&idle, "idle");
    let index = distance_table(|_| push_with(0), "index pushes");
    assert_own_demo_nearest(&index, "index pushes");
}
