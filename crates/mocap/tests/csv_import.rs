//! Importing CSV recordings: Motive's export with subject prefixes and millimetres, and the
//! shipped demonstrations of `demos/` exported to plain CSV and imported back.

mod common;

use std::path::PathBuf;

use common::scratch_dir;
use mocap::{import, read_demo, write_demo_csv, ImportConfig, ImportError, TrimConfig};

/// Marker A still, marker B moving 200 mm along x over 2 s at 100 Hz, a 3-frame occlusion.
fn motive_take() -> String {
    let mut s = String::from(
        "Format Version,1.23,Take Name,Take 1,Capture Frame Rate,100.000000,Export Frame Rate,\
         100.000000,Rotation Type,Quaternion,Length Units,Millimeters,Coordinate Space,Global\n\
         \n\
         ,Type,Marker,Marker,Marker,Marker,Marker,Marker\n\
         ,Name,Valve:A,Valve:A,Valve:A,Valve:B,Valve:B,Valve:B\n\
         ,ID,1,1,1,2,2,2\n\
         ,Parent,,,,,,\n\
         ,,Position,Position,Position,Position,Position,Position\n\
         Frame,Time (Seconds),X,Y,Z,X,Y,Z\n",
    );
    for f in 0..=300 {
        let t = f as f64 / 100.0;
        let x = if t < 0.5 {
            0.0
        } else if t > 2.5 {
            200.0
        } else {
            100.0 * (t - 0.5)
        };
        let b = if (120..=122).contains(&f) {
            ",,".to_string()
        } else {
            format!("{x},50,10")
        };
        s.push_str(&format!("{f},{t:.6},0,0,0,{b}\n"));
    }
    s
}

#[test]
fn motive_take_imports_with_prefix_stripping_mm_and_trimming() {
    let dir = scratch_dir("motive");
    let path = dir.join("take.csv");
    std::fs::write(&path, motive_take()).unwrap();
    let mut cfg = ImportConfig::new("valve", vec!["a".into(), "b".into()]);
    cfg.marker_map = ImportConfig::parse_marker_map("a=A, b=Valve:B").unwrap();
    cfg.trim = Some(TrimConfig {
        threshold_m: 0.0105,
        padding_s: 0.2,
    });
    let (demo, summary) = import(&path, &cfg).unwrap();
    // B is farther than 10.5 mm from its start from frame 61 (t = 0.61 s) and from its end up to
    // frame 239: with 0.2 s padding the window is frames 41..=259, 2.18 s, 11 steps at 5 Hz.
    assert_eq!(summary.window_frames, (41, 259));
    assert_eq!(demo.horizon(), 11);
    assert_eq!(summary.gaps_filled(), 1);
    for (k, row) in demo.positions.iter().enumerate() {
        let t = 0.41 + k as f64 / 5.0;
        let x = (0.1 * (t - 0.5)).clamp(0.0, 0.2);
        assert!(
            (row[1][0] - x).abs() < 1e-9,
            "step {k}: {} vs {x}",
            row[1][0]
        );
        assert!((row[1][1] - 0.05).abs() < 1e-12 && (row[1][2] - 0.01).abs() < 1e-12);
        assert_eq!(row[0], [0.0; 3]);
    }
    // Mid-motion the central difference is the true speed, 0.1 m/s.
    assert!((demo.velocities[5][1][0] - 0.1).abs() < 1e-9);
    assert_eq!(summary.markers[1].label, "Valve:B");
    // The last step is at 2.41 s, x = 0.191 m; the first at x = 0.
    assert!((summary.markers[1].range_of_motion_m[0] - 0.191).abs() < 1e-9);
    assert_eq!(demo.provenance.kind, "import");
    assert_eq!(demo.provenance.details["marker_map"]["a"], "Valve:A");

    // Without prefix stripping `A` is not a label.
    cfg.strip_subject_prefix = false;
    let e = import(&path, &cfg).unwrap_err();
    assert!(matches!(e, ImportError::Mapping { .. }), "{e}");
}

fn shipped_demos() -> Vec<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../demos");
    let mut out = Vec::new();
    let mut dirs = vec![root];
    while let Some(d) = dirs.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|x| x == "json") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Every shipped demonstration (their velocities are the central differences of their
/// positions, as the generator makes them through the importer) exported to CSV and imported
/// back gives the same positions, velocities and horizon.
#[test]
fn shipped_demos_round_trip_through_csv() {
    let dir = scratch_dir("shipped");
    let demos = shipped_demos();
    eprintln!("{} shipped demonstrations found", demos.len());
    for path in demos {
        let demo = read_demo(&path).unwrap_or_else(|e| panic!("{e}"));
        let csv = dir.join(format!("{}.csv", demo.name));
        write_demo_csv(&csv, &demo).unwrap();
        let mut cfg = ImportConfig::new(demo.task.clone(), demo.marker_names.clone());
        cfg.horizon = Some(demo.horizon());
        cfg.rate_hz = demo.rate_hz;
        cfg.trim = None;
        let (back, _) = import(&csv, &cfg).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back.horizon(), demo.horizon(), "{}", path.display());
        for t in 0..demo.horizon() {
            for (m, (p, q)) in back.positions[t].iter().zip(&demo.positions[t]).enumerate() {
                for a in 0..3 {
                    assert!(
                        (p[a] - q[a]).abs() < 1e-12,
                        "{} step {t} marker {m}",
                        path.display()
                    );
                    let (v, w) = (back.velocities[t][m][a], demo.velocities[t][m][a]);
                    assert!((v - w).abs() < 1e-9, "{} velocity step {t}", path.display());
                }
            }
        }
    }
}
