//! The four real C3D files of `../shared/mocap/`, checked against the figures of its README.

mod common;

use common::fixture;
use mocap::{
    frame::apply, import, list, read_recording, FrameSpec, GapLimit, ImportConfig, ImportError,
    LengthUnit,
};

struct Expected {
    file: &'static str,
    markers: usize,
    rate_hz: f64,
    frames: usize,
    first_frame: u64,
    units: LengthUnit,
    invalid: usize,
    markers_with_invalid: usize,
}

const EXPECTED: [Expected; 4] = [
    Expected {
        file: "vicon_nexus_treadmill_gait.c3d",
        markers: 124,
        rate_hz: 100.0,
        frames: 1206,
        first_frame: 45,
        units: LengthUnit::Millimetre,
        invalid: 2022,
        markers_with_invalid: 6,
    },
    Expected {
        file: "optitrack_walking_int_dec.c3d",
        markers: 12,
        rate_hz: 160.0,
        frames: 3361,
        first_frame: 0,
        units: LengthUnit::Millimetre,
        invalid: 2996,
        markers_with_invalid: 12,
    },
    Expected {
        file: "qualisys_qtm_gait.c3d",
        markers: 55,
        rate_hz: 200.0,
        frames: 340,
        first_frame: 705,
        units: LengthUnit::Millimetre,
        invalid: 0,
        markers_with_invalid: 0,
    },
    Expected {
        file: "wheelchair_racing_static_nan.c3d",
        markers: 41,
        rate_hz: 69.9,
        frames: 700,
        first_frame: 1,
        units: LengthUnit::Metre,
        invalid: 5883,
        markers_with_invalid: 12,
    },
];

#[test]
fn each_fixture_reads_with_the_readme_figures() {
    for e in &EXPECTED {
        let rec = read_recording(&fixture(e.file)).unwrap_or_else(|err| panic!("{err}"));
        assert_eq!(rec.labels().len(), e.markers, "{}: markers", e.file);
        assert!(
            (rec.rate_hz() - e.rate_hz).abs() < 1e-4,
            "{}: rate {}",
            e.file,
            rec.rate_hz()
        );
        assert_eq!(rec.frame_count(), e.frames, "{}: frames", e.file);
        assert_eq!(rec.first_frame(), e.first_frame, "{}: first frame", e.file);
        assert_eq!(rec.units(), Some(e.units), "{}: units", e.file);
        let missing = rec.missing_per_marker();
        assert_eq!(
            missing.iter().sum::<usize>(),
            e.invalid,
            "{}: invalid",
            e.file
        );
        assert_eq!(
            missing.iter().filter(|&&c| c > 0).count(),
            e.markers_with_invalid,
            "{}: markers with invalid samples",
            e.file
        );
        let info = list(&fixture(e.file)).unwrap();
        assert_eq!(info.frame_count, e.frames);
        let shown = info.to_string();
        assert!(shown.contains(&format!("{} markers", e.markers)), "{shown}");
    }
}

#[test]
fn vicon_invalid_samples_sit_only_in_model_outputs() {
    let rec = read_recording(&fixture("vicon_nexus_treadmill_gait.c3d")).unwrap();
    let missing = rec.missing_per_marker();
    for (label, &m) in rec.labels().iter().zip(&missing) {
        if m > 0 {
            assert!(
                [
                    "GroundReactionForce",
                    "NormalisedGRF",
                    "GroundReactionMoment"
                ]
                .iter()
                .any(|k| label.contains(k)),
                "invalid samples in {label}"
            );
        }
    }
    // The 26 physical markers come first and have no gaps.
    assert!(missing[..26].iter().all(|&m| m == 0));
}

#[test]
fn optitrack_dec_file_decodes_vax_scale_and_flags_0x8000() {
    let rec = read_recording(&fixture("optitrack_walking_int_dec.c3d")).unwrap();
    // Coordinates are int16 × POINT:SCALE mm; the VAX float in the header is 0.14490029 (the
    // README rounds it to 0.1449): all present samples are multiples of it.
    let scale = 0.144_900_29;
    let p = (0..rec.frame_count())
        .find_map(|f| rec.sample(f, 0))
        .expect("marker 0 is seen");
    for v in p {
        let k = v / scale;
        assert!(
            (k - k.round()).abs() < 1e-4,
            "{v} is not a multiple of {scale}"
        );
    }
    // Plausible walking data: metres-scale coordinates in millimetres.
    assert!(p.iter().any(|v| v.abs() > 10.0) && p.iter().all(|v| v.abs() < 1e5));
}

fn qualisys_markers(rec: &mocap::Recording) -> Vec<String> {
    rec.labels()[..3].to_vec()
}

#[test]
fn imported_positions_match_source_samples_after_units_and_frame() {
    let path = fixture("qualisys_qtm_gait.c3d");
    let rec = read_recording(&path).unwrap();
    let labels = qualisys_markers(&rec);
    let names = vec!["a".to_string(), "b".to_string(), "c".to_string()];
    let mut cfg = ImportConfig::new("test", names.clone());
    cfg.marker_map = names.iter().cloned().zip(labels.iter().cloned()).collect();
    cfg.trim = None;
    // A quarter turn about z and a shift.
    cfg.frame = "rigid:0,-1,0,1,0,0,0,0,1,0.5,-0.25,0.1".parse().unwrap();
    let (demo, summary) = import(&path, &cfg).unwrap();
    let FrameSpec::Rigid {
        rotation,
        translation,
    } = cfg.frame
    else {
        unreachable!()
    };
    // 200 Hz → 5 Hz: step k is source frame 40 k.
    assert_eq!(demo.horizon(), (340 - 1) / 40 + 1);
    assert_eq!(summary.window_frames, (705, 705 + 339));
    for (k, row) in demo.positions.iter().enumerate() {
        assert_eq!(row.len(), 3);
        for (m, got) in row.iter().enumerate() {
            let src = rec.sample(40 * k, m).unwrap().map(|v| v * 1e-3);
            let want = apply(&rotation, &translation, src);
            for a in 0..3 {
                assert!((got[a] - want[a]).abs() < 1e-12, "step {k} marker {m}");
            }
        }
    }
    demo.validate(None).unwrap();
    assert_eq!(demo.marker_names, names);
}

#[test]
fn vicon_import_with_trimming_and_centroid_frame() {
    let path = fixture("vicon_nexus_treadmill_gait.c3d");
    let rec = read_recording(&path).unwrap();
    let labels: Vec<String> = rec.labels()[..2].to_vec();
    let names = vec!["left".to_string(), "right".to_string()];
    let mut cfg = ImportConfig::new("test", names.clone());
    cfg.marker_map = names.iter().cloned().zip(labels).collect();
    cfg.frame = "centroid:0,0,0.1".parse().unwrap();
    let (demo, summary) = import(&path, &cfg).unwrap();
    // The markers' first-step centroid is at the requested origin.
    for a in 0..3 {
        let c = (demo.positions[0][0][a] + demo.positions[0][1][a]) / 2.0;
        assert!((c - [0.0, 0.0, 0.1][a]).abs() < 1e-12);
    }
    // 100 Hz → 5 Hz: step k is 20 k frames after the window start, shifted by the centroid.
    let w0 = (summary.window_frames.0 - rec.first_frame()) as usize;
    let c0: Vec<f64> = (0..3)
        .map(|a| (rec.sample(w0, 0).unwrap()[a] + rec.sample(w0, 1).unwrap()[a]) / 2.0 * 1e-3)
        .collect();
    for (k, row) in demo.positions.iter().enumerate() {
        let src = rec.sample(w0 + 20 * k, 1).unwrap();
        for a in 0..3 {
            let want = src[a] * 1e-3 - c0[a] + [0.0, 0.0, 0.1][a];
            assert!((row[1][a] - want).abs() < 1e-12);
        }
    }
    assert!(summary.markers[0].max_displacement_m > 0.01);
    let text = summary.to_string();
    assert!(
        text.contains("left <- ") && text.contains("range of motion"),
        "{text}"
    );
}

#[test]
fn optitrack_gaps_are_filled_up_to_the_limit_and_refused_beyond() {
    let path = fixture("optitrack_walking_int_dec.c3d");
    let rec = read_recording(&path).unwrap();
    let label = rec.labels()[0].clone();
    let mut cfg = ImportConfig::new("test", vec!["m".into()]);
    cfg.marker_map = vec![("m".into(), label.clone())];
    cfg.trim = None;
    cfg.max_gap = GapLimit::Frames(0);
    match import(&path, &cfg) {
        Err(e @ ImportError::GapTooLong { .. }) => {
            let text = e.to_string();
            assert!(text.contains("optitrack_walking_int_dec.c3d"), "{text}");
            assert!(text.contains(&label) && text.contains("frames"), "{text}");
        }
        other => panic!("expected a gap error, got {other:?}"),
    }
    cfg.max_gap = GapLimit::Seconds(10.0);
    let (demo, summary) = import(&path, &cfg).unwrap();
    assert!(summary.gaps_filled() > 0);
    demo.validate(None).unwrap();
}

#[test]
fn wheelchair_nan_samples_are_missing_and_units_are_metres() {
    let path = fixture("wheelchair_racing_static_nan.c3d");
    let rec = read_recording(&path).unwrap();
    let clean = rec
        .missing_per_marker()
        .iter()
        .position(|&m| m == 0)
        .unwrap();
    let mut cfg = ImportConfig::new("test", vec!["m".into()]);
    cfg.marker_map = vec![("m".into(), rec.labels()[clean].clone())];
    cfg.trim = None;
    cfg.rate_hz = 69.9f32 as f64;
    let (demo, _) = import(&path, &cfg).unwrap();
    // Metres already: the first step is the first sample.
    assert_eq!(demo.positions[0][0], rec.sample(0, clean).unwrap());
}
