//! Shared helpers of the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// The real C3D fixtures: `$MOCAP_FIXTURE_DIR`, else `../shared/mocap/` from the project root.
pub fn fixture_dir() -> PathBuf {
    match std::env::var_os("MOCAP_FIXTURE_DIR") {
        Some(d) => PathBuf::from(d),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/mocap"),
    }
}

pub fn fixture(name: &str) -> PathBuf {
    fixture_dir().join(name)
}

pub const FIXTURES: [&str; 4] = [
    "vicon_nexus_treadmill_gait.c3d",
    "optitrack_walking_int_dec.c3d",
    "qualisys_qtm_gait.c3d",
    "wheelchair_racing_static_nan.c3d",
];

/// A fresh, empty directory under the system temp dir for one test.
pub fn scratch_dir(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mocap-test-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create scratch dir");
    d
}
