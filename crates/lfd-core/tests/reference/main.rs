//! Reference test: every `*.json` case in `LFD_REFERENCE_DIR` (default
//! `../shared/reference/gps` relative to the project root) is dispatched on `config.kind` to a
//! check that compares lfd-core with the public GPS implementation's outputs, to the
//! tolerances of that folder's README. The MDGPS cases are kept in this repository
//! (`tests/reference/mdgps/`, from `scripts/gen_mdgps_reference.py`) and checked the same way.

mod common;
mod dynamics_checks;
mod fingerprint;
mod lqr_checks;
mod mdgps_checks;

use common::{Case, Check};
use std::path::PathBuf;

fn reference_dir() -> PathBuf {
    match std::env::var_os("LFD_REFERENCE_DIR") {
        Some(dir) => PathBuf::from(dir),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/gps"),
    }
}

fn all_checks() -> Vec<(&'static str, Check)> {
    let mut checks = lqr_checks::checks();
    checks.extend(dynamics_checks::checks());
    checks.extend(mdgps_checks::checks());
    checks
}

#[test]
fn every_reference_case_matches() {
    check_every_case_in(&reference_dir());
}

#[test]
fn every_mdgps_reference_case_matches() {
    check_every_case_in(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/reference/mdgps"));
}

/// Dispatches every `*.json` case in `dir` on its `config.kind`; fails listing every case
/// that does not match.
fn check_every_case_in(dir: &std::path::Path) {
    let entries = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("reference directory {} unreadable: {e}", dir.display()));
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no *.json case in {}", dir.display());
    let checks = all_checks();
    let mut failures = Vec::new();
    for file in &files {
        let case = match Case::load(file) {
            Ok(c) => c,
            Err(e) => {
                failures.push(e);
                continue;
            }
        };
        match checks.iter().find(|(kind, _)| *kind == case.kind) {
            Some((_, check)) => {
                if let Err(e) = check(&case) {
                    failures.push(format!("{}: {e}", case.name));
                }
            }
            None => failures.push(format!("{}: unknown kind `{}`", case.name, case.kind)),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} reference cases failed:\n{}",
        failures.len(),
        files.len(),
        failures.join("\n")
    );
}
