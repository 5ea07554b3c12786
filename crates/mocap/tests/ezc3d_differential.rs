//! The mocap crate's C3D reader against ezc3d (PyPI `ezc3d`, installed into the project's
//! `.venv` by `scripts/setup.sh`), the reader biomechanics labs rely on: on every `*.c3d` of the
//! fixture folder (`$MOCAP_FIXTURE_DIR`, else `../shared/mocap/`), of the repository's own
//! `tests/fixtures/c3d/` (other vendors' files, see its README) and on synthetic files that
//! ezc3d writes (`tests/ezc3d_dump.py make`), both readings agree on labels, rate, first
//! frame, frame count, units and every point coordinate, with missing samples in the same
//! places. A file that states more frames than its data holds whole is read as ezc3d reads
//! it, with a warning naming both counts; one whose data ends inside a frame is refused.

mod common;

use common::{fixture_dir, scratch_dir};
use mocap::read_recording;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn project_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Runs `tests/ezc3d_dump.py ARGS` with the project's Python; fails loudly where ezc3d is
/// missing rather than skipping the comparison.
fn ezc3d(args: &[&str]) -> Vec<u8> {
    let python = project_root().join(".venv/bin/python");
    let out = Command::new(&python)
        .arg(project_root().join("tests/ezc3d_dump.py"))
        .args(args)
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot run {} ({e}): run scripts/setup.sh, which installs ezc3d",
                python.display()
            )
        });
    assert!(
        out.status.success(),
        "ezc3d_dump.py {args:?} failed (is ezc3d installed? scripts/setup.sh installs it): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

fn c3d_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("c3d")))
        .collect();
    files.sort();
    files
}

/// Compares the two readings of `path` and returns how many coordinates were compared.
fn agree(path: &Path) -> usize {
    let name = path.display();
    let theirs: Value = serde_json::from_slice(&ezc3d(&["dump", path.to_str().unwrap()])).unwrap();
    let ours =
        read_recording(path).unwrap_or_else(|e| panic!("{name}: ezc3d reads it, we do not: {e}"));
    let labels: Vec<&str> = theirs["labels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l.as_str().unwrap())
        .collect();
    assert_eq!(ours.labels(), labels, "{name}: labels");
    let rate = theirs["rate"].as_f64().unwrap();
    assert!(
        (ours.rate_hz() - rate).abs() <= 1e-6 * rate,
        "{name}: rate {} against ezc3d's {rate}",
        ours.rate_hz()
    );
    // ezc3d counts from 0: a 1-based first frame F in the file is its F - 1 (and 0 stays 0).
    assert_eq!(
        ours.first_frame().saturating_sub(1),
        theirs["first_frame"].as_u64().unwrap(),
        "{name}: first frame"
    );
    assert_eq!(
        ours.frame_count() as u64,
        theirs["frames"].as_u64().unwrap(),
        "{name}: frames"
    );
    assert_eq!(
        ours.units_label(),
        theirs["units"].as_str().unwrap(),
        "{name}: units"
    );
    // Float files hold f32 coordinates: both readers widen them exactly. Integer files hold
    // int16 multiples of POINT:SCALE, which the two readers multiply in different precisions:
    // they must agree to within half an integer step.
    let scale = theirs["scale"].as_f64().unwrap();
    let tolerance = |v: f64| {
        if scale > 0.0 {
            scale / 2.0
        } else {
            f64::from(f32::EPSILON) * v.abs().max(1.0)
        }
    };
    let mut compared = 0;
    for (f, row) in theirs["points"].as_array().unwrap().iter().enumerate() {
        for (m, point) in row.as_array().unwrap().iter().enumerate() {
            match (ours.sample(f, m), point.as_array()) {
                (None, None) => {}
                (Some(p), Some(q)) => {
                    for (a, b) in p.iter().zip(q) {
                        let b = b.as_f64().unwrap();
                        assert!(
                            (a - b).abs() <= tolerance(b),
                            "{name}: frame {f} marker {m}: {a} against ezc3d's {b}"
                        );
                        compared += 1;
                    }
                }
                (a, b) => panic!(
                    "{name}: frame {f} marker {m}: missing {} here, {} in ezc3d",
                    a.is_none(),
                    b.is_none()
                ),
            }
        }
    }
    compared
}

/// The repository's own C3D files (see the README beside them).
fn repository_fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/c3d")
}

#[test]
fn every_fixture_reads_as_ezc3d_reads_it() {
    for dir in [fixture_dir(), repository_fixtures()] {
        assert!(
            !c3d_files(&dir).is_empty(),
            "no C3D fixtures in {}",
            dir.display()
        );
    }
    for file in [c3d_files(&fixture_dir()), c3d_files(&repository_fixtures())].concat() {
        let compared = agree(&file);
        assert!(compared > 0, "{}: no coordinates compared", file.display());
    }
}

#[test]
fn the_ndi_export_that_states_1149_frames_reads_as_its_29_with_a_warning() {
    let rec = read_recording(&repository_fixtures().join("ndi_optotrak_states_more_frames.c3d"))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((rec.labels().len(), rec.frame_count()), (54, 29));
    assert!((rec.rate_hz() - 30.0).abs() < 1e-9);
    // Its header and POINT:FRAMES both state 1149; the data holds 29 whole frames.
    let warnings = rec.warnings().join("\n");
    assert!(
        warnings.contains("POINT:FRAMES states 1149 frames")
            && warnings.contains("holds 29 whole frames"),
        "{warnings}"
    );
}

#[test]
fn a_header_past_point_frames_is_read_as_ezc3d_reads_it_with_a_warning() {
    let dir = scratch_dir("ezc3d-synthetic");
    ezc3d(&["make", dir.to_str().unwrap()]);
    let file = dir.join("header_past_frames.c3d");
    agree(&file);
    let rec = read_recording(&file).unwrap();
    assert_eq!(rec.frame_count(), 29);
    let warnings = rec.warnings().join("\n");
    assert!(
        warnings.contains("1 to 1149: 1149 frames")
            && warnings.contains("POINT:FRAMES (29 frames)"),
        "{warnings}"
    );

    // ezc3d reads what the truncated file holds; we refuse it, naming the missing data.
    let truncated = dir.join("truncated_data.c3d");
    let err = read_recording(&truncated).unwrap_err().to_string();
    assert!(
        err.contains("truncated_data.c3d")
            && err.contains("29 frames")
            && err.contains("truncated?"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
