//! Bad input: every case is a typed error whose message names the file and the problem.

mod common;

use std::path::Path;

use common::{fixture, scratch_dir};
use mocap::{import, list, GapLimit, ImportConfig, ImportError};

fn write(dir: &Path, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn assert_names_file(e: &ImportError, file: &Path, needle: &str) {
    let text = e.to_string();
    let name = file.file_name().unwrap().to_string_lossy();
    assert!(
        text.contains(&*name),
        "message does not name the file: {text}"
    );
    assert!(
        text.contains(needle),
        "message does not say `{needle}`: {text}"
    );
    assert_eq!(e.file(), file);
}

/// A plain CSV of one marker moving 0.1 m along x over `seconds` at 100 Hz.
fn moving_csv(seconds: f64, gap: Option<(usize, usize)>) -> String {
    let frames = (seconds * 100.0) as usize + 1;
    let mut s = String::from("# units: m\ntime,a_x,a_y,a_z,b_x,b_y,b_z\n");
    for f in 0..frames {
        let t = f as f64 / 100.0;
        let x = 0.1 * t / seconds;
        let a = match gap {
            Some((g0, g1)) if (g0..=g1).contains(&f) => ",,".to_string(),
            _ => format!("{x},0,0"),
        };
        s.push_str(&format!("{t},{a},{x},1,0\n"));
    }
    s
}

fn config(markers: &[&str]) -> ImportConfig {
    let mut c = ImportConfig::new("test", markers.iter().map(|s| s.to_string()).collect());
    c.trim = None;
    c
}

#[test]
fn truncated_c3d() {
    let dir = scratch_dir("truncated");
    let bytes = std::fs::read(fixture("qualisys_qtm_gait.c3d")).unwrap();
    // The file ends in block padding, so cuts go well into the data.
    for cut in [100, 600, 5000, bytes.len() / 2, bytes.len() * 9 / 10] {
        let p = write(&dir, "cut.c3d", &bytes[..cut]);
        let e = list(&p).unwrap_err();
        assert!(matches!(e, ImportError::C3d { .. }), "{e}");
        assert_names_file(&e, &p, "C3D");
    }
    let p = write(&dir, "cut.c3d", &bytes[..bytes.len() / 2]);
    assert_names_file(&list(&p).unwrap_err(), &p, "past the end");
}

#[test]
fn corrupted_c3d_is_an_error_or_a_valid_recording() {
    let dir = scratch_dir("corrupted");
    let bytes = std::fs::read(fixture("vicon_nexus_treadmill_gait.c3d")).unwrap();
    // Corrupt the header and parameter section, where a flip changes the structure.
    let mut bad = bytes.clone();
    bad[1] = 0x51;
    let p = write(&dir, "bad.c3d", &bad);
    assert_names_file(&list(&p).unwrap_err(), &p, "not the C3D key");
    let mut bad = bytes.clone();
    bad[512 + 3] = 99;
    let p = write(&dir, "bad.c3d", &bad);
    assert_names_file(&list(&p).unwrap_err(), &p, "processor type 99");
    // Random flips in the first 8 kB: never a panic, an error names the file.
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for _ in 0..100 {
        let mut bad = bytes.clone();
        for _ in 0..8 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let at = (state % 8192) as usize;
            bad[at] ^= 1 << (state >> 60 & 7);
        }
        let p = write(&dir, "flip.c3d", &bad);
        if let Err(e) = list(&p) {
            assert_eq!(e.file(), p.as_path());
        }
    }
}

#[test]
fn not_motion_capture() {
    let dir = scratch_dir("notmocap");
    let png = [
        0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a, 0, 0, 0, 13, b'I', b'H', b'D', b'R',
    ];
    let mut png = png.to_vec();
    png.resize(2048, 0);
    let p = write(&dir, "image.png", &png);
    let e = list(&p).unwrap_err();
    assert!(matches!(e, ImportError::NotMotionCapture { .. }), "{e}");
    assert_names_file(&e, &p, "not a motion-capture recording");
    let p = write(&dir, "image.c3d", &png);
    assert_names_file(&list(&p).unwrap_err(), &p, "C3D");
    let p = write(&dir, "notes.csv", b"Dear diary,\ntoday I moved a valve.\n");
    assert_names_file(&list(&p).unwrap_err(), &p, "expected `time`");
    let p = write(&dir, "notes.txt", b"");
    assert_names_file(&list(&p).unwrap_err(), &p, "no header row");
}

#[test]
fn missing_marker_named_in_the_mapping() {
    let path = fixture("qualisys_qtm_gait.c3d");
    let mut c = config(&["a"]);
    c.marker_map = vec![("a".into(), "NoSuchMarker".into())];
    let e = import(&path, &c).unwrap_err();
    assert!(matches!(e, ImportError::Mapping { .. }), "{e}");
    assert_names_file(
        &e,
        &path,
        "label `NoSuchMarker` (for task marker `a`) is not in",
    );
}

#[test]
fn mismatched_marker_count_for_the_task() {
    let dir = scratch_dir("count");
    let p = write(&dir, "two.csv", moving_csv(2.0, None).as_bytes());
    let mut c = config(&["a", "b", "c"]);
    c.marker_map = vec![("a".into(), "a".into()), ("b".into(), "b".into())];
    let e = import(&p, &c).unwrap_err();
    assert!(matches!(e, ImportError::Layout { .. }), "{e}");
    assert_names_file(&e, &p, "the mapping gives 2 markers");
    let mut c = config(&["a"]);
    c.marker_map = vec![("a".into(), "a".into()), ("b".into(), "b".into())];
    assert_names_file(
        &import(&p, &c).unwrap_err(),
        &p,
        "task `test` has 1 markers",
    );
}

#[test]
fn gaps_longer_than_the_limit() {
    let dir = scratch_dir("gaps");
    let p = write(&dir, "gap.csv", moving_csv(2.0, Some((50, 79))).as_bytes());
    let mut c = config(&["a", "b"]);
    c.max_gap = GapLimit::Seconds(0.2);
    let e = import(&p, &c).unwrap_err();
    assert_names_file(&e, &p, "marker `a` (label `a`) is missing for 30 frames");
    assert!(e.to_string().contains("frames 50..=79"), "{e}");
    // Within the limit it is filled exactly (the motion is linear in time).
    c.max_gap = GapLimit::Frames(30);
    let (demo, summary) = import(&p, &c).unwrap();
    assert_eq!(summary.gaps_filled(), 1);
    for (k, row) in demo.positions.iter().enumerate() {
        let x = 0.1 * (k as f64 / 5.0) / 2.0;
        assert!((row[0][0] - x).abs() < 1e-12, "step {k}");
    }
}

#[test]
fn nan_and_infinite_csv_samples() {
    let dir = scratch_dir("nan");
    for (bad, word) in [("NaN", "NaN"), ("inf", "inf"), ("-Infinity", "-Infinity")] {
        let text = moving_csv(1.0, None).replacen("0.001,0,0", &format!("{bad},0,0"), 1);
        let p = write(&dir, "nan.csv", text.as_bytes());
        let e = list(&p).unwrap_err();
        assert!(matches!(e, ImportError::Csv { .. }), "{e}");
        assert_names_file(&e, &p, &format!("non-finite value `{word}`"));
        assert!(e.to_string().contains("line 4"), "{e}");
    }
}

#[test]
fn recording_too_short_for_the_horizon() {
    let dir = scratch_dir("short");
    let p = write(&dir, "short.csv", moving_csv(1.0, None).as_bytes());
    let mut c = config(&["a", "b"]);
    c.horizon = Some(20);
    let e = import(&p, &c).unwrap_err();
    assert!(matches!(e, ImportError::TooShort { .. }), "{e}");
    assert_names_file(&e, &p, "too short for the task's horizon: 6 steps");
    c.horizon = Some(6);
    assert_eq!(import(&p, &c).unwrap().0.horizon(), 6);
}

#[test]
fn truncated_and_malformed_csv() {
    let dir = scratch_dir("csvbad");
    let full = moving_csv(1.0, None);
    let cut = &full[..full.len() - 7];
    let p = write(&dir, "cut.csv", cut.as_bytes());
    let e = list(&p).unwrap_err();
    assert_names_file(&e, &p, "cells, the header has 7");
    let p = write(
        &dir,
        "units.csv",
        full.replace("# units: m\n", "").as_bytes(),
    );
    let e = import(&p, &config(&["a", "b"])).unwrap_err();
    assert_names_file(&e, &p, "does not state its units");
    let motive = "Format Version,1.23,Length Units,Millimeters\n\n,Type,Marker\n";
    let p = write(&dir, "motive.csv", motive.as_bytes());
    assert_names_file(&list(&p).unwrap_err(), &p, "Frame,Time");
}

#[test]
fn missing_file() {
    let p = Path::new("/nonexistent/dir/take.c3d");
    let e = list(p).unwrap_err();
    assert_names_file(&e, p, "cannot read");
}
