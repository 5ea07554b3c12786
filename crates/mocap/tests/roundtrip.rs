//! A demonstration exported to plain CSV and imported back is the same demonstration; demo
//! JSON files are written atomically and read with field errors.

mod common;

use common::scratch_dir;
use lfd_core::demo::DEMO_FORMAT_VERSION;
use lfd_core::{Demo, Provenance};
use mocap::csv::plain_csv_of_demo;
use mocap::{
    central_difference_velocities, import, read_demo, write_demo_atomic, ImportConfig, ImportError,
};

/// A two-marker minimum-jerk rotation about z, 25 steps at 5 Hz, velocities by the importer's
/// rule.
fn demo() -> Demo {
    let rate = 5.0;
    let steps = 25;
    let names = vec!["valve_a".to_string(), "valve_b".to_string()];
    let positions: Vec<Vec<[f64; 3]>> = (0..steps)
        .map(|t| {
            let s = t as f64 / (steps - 1) as f64;
            let phase = 10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5);
            let angle = 0.61 * phase;
            vec![
                [0.05 * angle.cos(), 0.05 * angle.sin(), 0.1],
                [-0.05 * angle.cos(), -0.05 * angle.sin(), 0.1],
            ]
        })
        .collect();
    let velocities = central_difference_velocities(&positions, rate);
    let d = 12;
    let tracking_covariance = (0..d)
        .map(|i| (0..d).map(|j| if i == j { 1e-4 } else { 0.0 }).collect())
        .collect();
    Demo {
        format_version: DEMO_FORMAT_VERSION,
        task: "valve".into(),
        name: "clockwise".into(),
        marker_names: names,
        rate_hz: rate,
        positions,
        velocities,
        tracking_covariance,
        provenance: Provenance {
            kind: "synthetic".into(),
            source: "test".into(),
            details: Default::default(),
        },
    }
}

#[test]
fn exported_demo_imports_back_the_same() {
    let d = demo();
    let dir = scratch_dir("roundtrip");
    let csv = dir.join("clockwise.csv");
    std::fs::write(&csv, plain_csv_of_demo(&d).unwrap()).unwrap();
    let mut cfg = ImportConfig::new("valve", d.marker_names.clone());
    cfg.horizon = Some(d.horizon());
    cfg.trim = None;
    cfg.rate_hz = d.rate_hz;
    cfg.tracking.position_m = 0.01;
    cfg.tracking.velocity_m_per_s = Some(0.01);
    let (back, summary) = import(&csv, &cfg).unwrap();
    assert_eq!(back.marker_names, d.marker_names);
    assert_eq!(back.horizon(), d.horizon());
    assert_eq!(summary.steps_dropped, 0);
    for t in 0..d.horizon() {
        for m in 0..2 {
            for a in 0..3 {
                assert!((back.positions[t][m][a] - d.positions[t][m][a]).abs() < 1e-12);
                assert!((back.velocities[t][m][a] - d.velocities[t][m][a]).abs() < 1e-9);
            }
        }
    }
    assert_eq!(back.tracking_covariance, d.tracking_covariance);
    // With trimming on, the window keeps the motion and its padding.
    cfg.trim = Some(mocap::TrimConfig {
        threshold_m: 0.001,
        padding_s: 0.0,
    });
    cfg.horizon = None;
    let (trimmed, _) = import(&csv, &cfg).unwrap();
    assert!(trimmed.horizon() < d.horizon() && trimmed.horizon() > d.horizon() / 2);
}

#[test]
fn demo_json_atomic_write_and_checked_read() {
    let d = demo();
    let dir = scratch_dir("json");
    let path = dir.join("clockwise.json");
    write_demo_atomic(&path, &d).unwrap();
    assert_eq!(read_demo(&path).unwrap(), d);
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty());
    // A broken demo is refused before anything is written.
    let mut bad = d.clone();
    bad.velocities.pop();
    let other = dir.join("bad.json");
    assert!(matches!(
        write_demo_atomic(&other, &bad),
        Err(ImportError::InvalidDemo { .. })
    ));
    assert!(!other.exists());
    // A syntax error has its line and column; a field error names the field.
    std::fs::write(&other, "{\n  \"format_version\": 1,\n  \"task\": \n}").unwrap();
    match read_demo(&other).unwrap_err() {
        ImportError::Json { line, .. } => assert_eq!(line, 4),
        e => panic!("{e}"),
    }
    let mut text = serde_json::to_string_pretty(&bad).unwrap();
    std::fs::write(&other, &text).unwrap();
    let e = read_demo(&other).unwrap_err();
    assert!(
        e.to_string().contains("velocities") && e.to_string().contains("bad.json"),
        "{e}"
    );
    text = text.replace("\"rate_hz\": 5.0", "\"rate_hz\": \"fast\"");
    std::fs::write(&other, &text).unwrap();
    let e = read_demo(&other).unwrap_err();
    assert!(matches!(e, ImportError::Json { .. }), "{e}");
    assert!(e.to_string().contains("line"), "{e}");
}

/// A demo that fails its check is refused with the numerics crate's error kept as the source
/// (reachable through `Error::source`), and the message reads as that error after the file.
#[test]
fn an_invalid_demo_keeps_the_check_error_as_its_source() {
    let mut bad = demo();
    bad.velocities.pop();
    let path = scratch_dir("invalid-source").join("bad.json");
    let error = write_demo_atomic(&path, &bad).unwrap_err();
    let check = std::error::Error::source(&error)
        .and_then(|e| e.downcast_ref::<lfd_core::LfdError>())
        .expect("the LfdError as the source");
    assert_eq!(
        error.to_string(),
        format!("{}: invalid demonstration: {check}", path.display())
    );
}
