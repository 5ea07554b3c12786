//! The shipped demonstrations: deterministic, the intended object motions, and the files in
//! `demos/` are exactly what the generator writes.

use std::path::PathBuf;

use demo_gen::{generate, shipped_specs};
use hand_sim::objects::measures_from_markers;
use hand_sim::{HandParams, Measure, Scene};
use lfd_core::Environment;

#[test]
fn generation_is_deterministic() {
    for spec in shipped_specs().iter().take(2) {
        let a = serde_json::to_string_pretty(&generate(spec).unwrap()).unwrap();
        let b = serde_json::to_string_pretty(&generate(spec).unwrap()).unwrap();
        assert_eq!(a, b, "{}", spec.name);
    }
}

#[test]
fn objects_move_as_specified() {
    for spec in shipped_specs() {
        let demo = generate(&spec).unwrap();
        let scene = Scene::new(spec.task, HandParams::default()).unwrap();
        let c = scene.condition_index(spec.condition).unwrap();
        let origin = scene.placements()[c].object_origin;
        assert_eq!(demo.horizon(), scene.horizon());
        assert_eq!(demo.rate_hz, scene.control_rate_hz());
        demo.validate(Some(scene.layout())).unwrap();
        let first = measures_from_markers(spec.task, origin, &demo.positions[0]);
        let last = measures_from_markers(spec.task, origin, &demo.positions[demo.horizon() - 1]);
        match spec.task.name() {
            "valve" => {
                let want = spec.to_q[0].to_degrees();
                assert!(
                    (last[&Measure::RotationDeg] - want).abs() < 3.0,
                    "{}: {last:?}",
                    spec.name
                );
                assert!(
                    first[&Measure::RotationDeg].abs() < 3.0,
                    "{}: {first:?}",
                    spec.name
                );
            }
            "abacus" => {
                assert!(
                    (last[&Measure::YellowCm] - 8.4).abs() < 0.3,
                    "{}: {last:?}",
                    spec.name
                );
                assert!(last[&Measure::OrangeCm].abs() < 0.3 && last[&Measure::RedCm].abs() < 0.3);
                assert!(first[&Measure::YellowCm].abs() < 0.3);
            }
            _ => {
                assert!((last[&Measure::HeightM] - 0.1).abs() < 0.003, "{last:?}");
                assert!(first[&Measure::HeightM].abs() < 0.003, "{first:?}");
                // Still before the lift starts at 8 s (step 40).
                assert!((demo.positions[39][1][2] - demo.positions[0][1][2]).abs() < 0.003);
            }
        }
        // The noise is there: velocities at rest are small but not zero.
        let v0 = demo.velocities[0][0];
        assert!(v0.iter().any(|v| *v != 0.0) && v0.iter().all(|v| v.abs() < 0.05));
    }
}

#[test]
fn shipped_files_are_what_the_generator_writes() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../demos");
    for spec in shipped_specs() {
        let path = root
            .join(spec.task.name())
            .join(format!("{}.json", spec.name));
        let on_disk = std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (run `{}`)", path.display(), demo_gen::COMMAND));
        let mut want = serde_json::to_string_pretty(&generate(&spec).unwrap()).unwrap();
        want.push('\n');
        assert!(
            on_disk == want,
            "{} differs from a regeneration",
            path.display()
        );
    }
}
