//! `gps-cli import-demo` on the real C3D recordings in `../shared/mocap/` (or
//! `$MOCAP_FIXTURE_DIR`): `--list`, `--dry-run`, a real import that training accepts, and bad
//! input that fails with a message naming the file and writes nothing.

mod common;

use common::*;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    let path = mocap_fixture_dir().join(name);
    assert!(
        path.exists(),
        "{} is missing (set MOCAP_FIXTURE_DIR to the folder of the real C3D files)",
        path.display()
    );
    path
}

/// Two physical markers of the Vicon recording, mapped to the valve's lever markers.
const VICON_TO_VALVE: &str = "lever_a=LASIS,lever_b=RASIS";

fn import(file: &Path, extra: &[&str]) -> Run {
    let mut args = vec!["import-demo".to_string(), file.display().to_string()];
    args.extend(extra.iter().map(|s| s.to_string()));
    gps_cli(args)
}

#[test]
fn list_reports_markers_rate_frames_and_units_of_each_fixture() {
    // The figures of ../shared/mocap/README.md.
    let cases = [
        ("vicon_nexus_treadmill_gait.c3d", 124, "100", 1206, "mm"),
        ("optitrack_walking_int_dec.c3d", 12, "160", 3361, "mm"),
        ("qualisys_qtm_gait.c3d", 55, "200", 340, "mm"),
        ("wheelchair_racing_static_nan.c3d", 41, "69.9", 700, "m"),
    ];
    for (name, markers, rate, frames, units) in cases {
        let out = import(&fixture(name), &["--list"])
            .expect_success(name)
            .stdout;
        let header = out.lines().next().unwrap();
        assert!(header.contains(&format!("{markers} markers")), "{header}");
        assert!(
            header.contains(&format!(", {rate}")) && header.contains(" Hz"),
            "{header}"
        );
        assert!(header.contains(&format!("{frames} frames")), "{header}");
        assert!(header.ends_with(&format!("units {units}")), "{header}");
        // One line per marker after the header.
        assert_eq!(
            out.lines().count(),
            1 + markers,
            "{name}: one line per marker"
        );
    }
    // The OptiTrack file's invalid samples (4th word 0x8000) are reported as missing.
    let out = import(&fixture("optitrack_walking_int_dec.c3d"), &["--list"]).stdout;
    let missing: usize = out
        .lines()
        .skip(1)
        .map(|l| {
            l.split(": ")
                .nth(1)
                .unwrap()
                .split_whitespace()
                .next()
                .unwrap()
                .parse::<usize>()
                .unwrap()
        })
        .sum();
    assert_eq!(missing, 2996, "the README's count of invalid samples");
}

#[test]
fn dry_run_describes_the_import_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("gait.c3d");
    std::fs::copy(fixture("vicon_nexus_treadmill_gait.c3d"), &copy).unwrap();
    let out = import(
        &copy,
        &["--task", "valve", "--markers", VICON_TO_VALVE, "--dry-run"],
    )
    .expect_success("dry run")
    .stdout;
    assert!(out.contains("124 markers, 100 Hz, 1206 frames"), "{out}");
    assert!(out.contains("25 steps at 5 Hz"), "{out}");
    assert!(
        out.contains("lever_a <- LASIS") && out.contains("lever_b <- RASIS"),
        "{out}"
    );
    assert!(out.contains("range of motion"), "{out}");
    let files: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(files.len(), 1, "--dry-run wrote a file");
}

#[test]
fn import_writes_a_demonstration_that_training_accepts() {
    let dir = tempfile::tempdir().unwrap();
    let demo_path = dir.path().join("gait_valve.json");
    let out = import(
        &fixture("vicon_nexus_treadmill_gait.c3d"),
        &[
            "--task",
            "valve",
            "--markers",
            VICON_TO_VALVE,
            "--name",
            "gait",
            "--out",
            demo_path.to_str().unwrap(),
        ],
    )
    .expect_success("import")
    .stdout;
    assert!(out.contains("gait_valve.json"), "{out}");
    let demo: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&demo_path).unwrap()).unwrap();
    assert_eq!(demo["task"], "valve");
    assert_eq!(demo["name"], "gait");
    assert_eq!(
        demo["marker_names"],
        serde_json::json!(["lever_a", "lever_b"])
    );
    assert_eq!(demo["rate_hz"], 5.0);
    let positions = demo["positions"].as_array().unwrap();
    assert_eq!(positions.len(), 25, "the valve's horizon");
    for step in positions {
        for marker in step.as_array().unwrap() {
            for v in marker.as_array().unwrap() {
                let v = v.as_f64().unwrap();
                // Pelvis markers about a metre up: metres, not millimetres.
                assert!(v.is_finite() && v.abs() < 3.0, "{v} is not in metres");
            }
        }
    }
    // The importer's output is a valid demonstration for the valve: training loads it.
    let config = write_file(
        dir.path(),
        "with_import.toml",
        &format!(
            "{SHORT_CONFIG}\n[demos]\nfiles = [\"demos/valve/clockwise.json\", \"demos/valve/anticlockwise.json\", {:?}]\n",
            demo_path.display().to_string()
        ),
    );
    let run = dir.path().join("run");
    train_valve(&run, &["--config", &config, "--iterations", "1"])
        .expect_success("training with the imported demonstration");
    let log = read_log(&run.join("run.mcap"));
    let weights = bodies(&log, "/correspondence/train_cw");
    assert_eq!(
        weights[0]["demos"],
        serde_json::json!(["clockwise", "anticlockwise", "gait"])
    );
}

/// Asserts `import-demo FILE ARGS --out OUT` fails naming `needles` and leaves no OUT.
fn assert_import_rejected(what: &str, file: &Path, args: &[&str], needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.json");
    let mut all = args.to_vec();
    all.extend(["--out", out.to_str().unwrap()]);
    import(file, &all).expect_error(what, needles);
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert!(
        left.is_empty(),
        "{what}: files were left in the output folder"
    );
}

#[test]
fn bad_recordings_fail_naming_the_file_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let source = std::fs::read(fixture("vicon_nexus_treadmill_gait.c3d")).unwrap();
    let valve = ["--task", "valve", "--markers", VICON_TO_VALVE];
    // Cut inside the parameter section, and inside the data section.
    for (name, len) in [("cut_header.c3d", 3000), ("cut_data.c3d", source.len() / 2)] {
        let path = dir.path().join(name);
        std::fs::write(&path, &source[..len]).unwrap();
        assert_import_rejected(name, &path, &valve, &[name]);
        import(&path, &["--list"]).expect_error(name, &[name]);
    }
    let text = dir.path().join("notes.c3d");
    std::fs::write(&text, "this is not motion capture\n".repeat(40)).unwrap();
    assert_import_rejected("not a C3D file", &text, &valve, &["notes.c3d"]);
    let csv = dir.path().join("notes.csv");
    std::fs::write(&csv, "hello,world\n1,2\n").unwrap();
    assert_import_rejected("not a marker CSV", &csv, &valve, &["notes.csv"]);
}

#[test]
fn bad_mappings_fail_naming_the_problem_and_write_nothing() {
    let vicon = fixture("vicon_nexus_treadmill_gait.c3d");
    assert_import_rejected(
        "missing marker",
        &vicon,
        &[
            "--task",
            "valve",
            "--markers",
            "lever_a=LASIS,lever_b=NO_SUCH_MARKER",
        ],
        &["vicon_nexus_treadmill_gait.c3d", "NO_SUCH_MARKER"],
    );
    assert_import_rejected(
        "recording shorter than the horizon",
        &fixture("qualisys_qtm_gait.c3d"),
        &[
            "--task",
            "valve",
            "--markers",
            "lever_a=L_IAS,lever_b=L_IPS",
        ],
        &["qualisys_qtm_gait.c3d", "too short"],
    );
    assert_import_rejected(
        "a marker that is never seen (all NaN)",
        &fixture("wheelchair_racing_static_nan.c3d"),
        &[
            "--task",
            "valve",
            "--markers",
            "lever_a=Probe1,lever_b=Probe2",
        ],
        &["wheelchair_racing_static_nan.c3d", "Probe1"],
    );
}

#[test]
fn list_into_a_closed_pipe_ends_without_a_panic() {
    use std::process::{Command, Stdio};
    // As `gps-cli import-demo --list FILE | head -0`: the reader is gone before the first write.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let output = Command::new(BIN)
        .args(["import-demo", "--list"])
        .arg(fixture("vicon_nexus_treadmill_gait.c3d"))
        .stdout(Stdio::from(writer))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
        .wait_with_output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(output.status.success(), "{:?}: {stderr}", output.status);
}

/// A C3D file written by ezc3d (`tests/ezc3d_dump.py make`) whose header states frames 1 to
/// 1149 while POINT:FRAMES and the data hold 29, as an NDI Optotrak export does.
fn header_past_frames_file(dir: &Path) -> PathBuf {
    let status = std::process::Command::new(project_root().join(".venv/bin/python"))
        .arg(project_root().join("tests/ezc3d_dump.py"))
        .arg("make")
        .arg(dir)
        .status()
        .expect("the project's Python runs (scripts/setup.sh installs it with ezc3d)");
    assert!(
        status.success(),
        "ezc3d_dump.py make failed: is ezc3d installed?"
    );
    dir.join("header_past_frames.c3d")
}

#[test]
fn list_and_dry_run_read_a_header_past_point_frames_and_warn_on_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let file = header_past_frames_file(dir.path());
    let run = gps_cli(["import-demo", "--list", file.to_str().unwrap()]).expect_success("--list");
    // stdout keeps its shape: the summary line, then one line per marker.
    let lines: Vec<&str> = run.stdout.lines().collect();
    assert!(
        lines[0].ends_with("(C3D): 5 markers, 5 Hz, 29 frames from frame 1, units mm"),
        "{}",
        run.stdout
    );
    assert_eq!(lines.len(), 6, "{}", run.stdout);
    assert!(lines[1..]
        .iter()
        .all(|l| l.starts_with("  m") && l.ends_with("missing samples")));
    for needle in [
        "warning",
        "header_past_frames.c3d",
        "1149 frames",
        "POINT:FRAMES (29 frames)",
        "using POINT:FRAMES",
    ] {
        assert!(
            run.stderr.contains(needle),
            "stderr lacks `{needle}`: {}",
            run.stderr
        );
    }
    let run = gps_cli([
        "import-demo",
        "--dry-run",
        "--task",
        "valve",
        "--markers",
        "lever_a=m1,lever_b=m2",
        "--trim-threshold-m",
        "0",
        file.to_str().unwrap(),
    ])
    .expect_success("--dry-run");
    assert!(run.stdout.contains("29 frames"), "{}", run.stdout);
    assert!(
        run.stderr.contains("1149 frames") && run.stderr.contains("using POINT:FRAMES"),
        "--dry-run warns too: {}",
        run.stderr
    );
}
