//! Bit-identity guard: fingerprints of the solver outputs that `solver_bench` times (the η
//! search on `lqr_dgd_realistic.json`, the dynamics fit with the GMM prior on
//! `dynamics_fit_realistic.json`), pinned to the values lfd-core produced before it was
//! sped up (issue 17). The reference checks allow a tolerance; these catch any change of
//! any bit (a deliberate change of the summation order must update them and say why).
//! The inputs are parsed with serde_json's `float_roundtrip` (the workspace's setting), so
//! they are the nearest f64 to the file's decimals however the test is built.

use crate::common::Case;
use crate::dynamics_checks::{batch_of, fitted_prior};
use crate::lqr_checks::{controller, cost, dynamics_from, max_ent, sizes};
use lfd_core::dynamics_fit::fit_dynamics_with_prior;
use lfd_core::lqg::{dual_gradient_descent, DualSettings, TrajOptAugmentation};

/// FNV-1a (64 bit) over the bit patterns of `values`, folded into `hash`.
fn fnv1a<'a>(mut hash: u64, values: impl IntoIterator<Item = &'a f64>) -> u64 {
    for v in values {
        for byte in v.to_bits().to_le_bytes() {
            hash ^= u64::from(byte);
            hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    hash
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// The η search's controller (K, k, Σ), η and per-step KL.
fn dgd_fingerprint(case: &Case) -> u64 {
    let (t, dx, du) = sizes(case).unwrap();
    let prev = controller(case, "prev_", t, dx, du).unwrap();
    let cost = cost(case, t, dx, du).unwrap();
    let aug = TrajOptAugmentation::new(&cost, &prev, max_ent(case)).unwrap();
    let dynamics = dynamics_from(&case.inputs, t, dx, du, true).unwrap();
    let settings = DualSettings {
        initial_kl_multiplier: case.input_f64("eta").unwrap(),
        base_kl_step: case.input_f64("base_kl_step").unwrap(),
        step_mult: case.input_f64("step_mult").unwrap(),
        ..DualSettings::default()
    };
    let (x0_mean, x0_cov) = (case.input("x0mu").unwrap(), case.input("x0sigma").unwrap());
    let r = dual_gradient_descent(
        &dynamics,
        &x0_mean.data,
        &x0_cov.data,
        &aug,
        &prev,
        &settings,
        0,
    )
    .unwrap();
    let c = &r.controller;
    let hash = fnv1a(FNV_OFFSET, c.gains());
    let hash = fnv1a(hash, c.biases());
    let hash = fnv1a(hash, c.covariances());
    let hash = fnv1a(hash, &[r.kl_multiplier, r.kl_divergence]);
    fnv1a(hash, &r.kl_per_step)
}

/// The fitted dynamics (F, f, Σ).
fn dynamics_fingerprint(case: &Case) -> u64 {
    let batch = batch_of(case).unwrap();
    let prior = fitted_prior(case, &batch).unwrap();
    let regularization = case.input_f64("regularization").unwrap();
    let d = fit_dynamics_with_prior(&batch, &prior, regularization).unwrap();
    let hash = fnv1a(FNV_OFFSET, &d.matrix);
    let hash = fnv1a(hash, &d.offset);
    fnv1a(hash, &d.covariance)
}

/// The case `name` of the reference folder if it is the one the fingerprints were taken
/// on (its `config.input_seed` is `seed`); another set of vectors (the held-out realistic
/// set) has other inputs and is skipped.
fn pinned_case(name: &str, seed: [u64; 3]) -> Option<Case> {
    let case = Case::load(&crate::reference_dir().join(name)).ok()?;
    if case.config["input_seed"] == serde_json::json!(seed) {
        Some(case)
    } else {
        eprintln!("{name}: not the pinned inputs, fingerprint skipped");
        None
    }
}

#[test]
fn benchmarked_eta_search_output_is_bit_identical_to_the_pinned_one() {
    if let Some(case) = pinned_case("lqr_dgd_realistic.json", [20240611, 5, 1]) {
        let got = dgd_fingerprint(&case);
        assert_eq!(got, 0xe3e7_5801_bb29_56d2, "now 0x{got:016x}");
    }
}

#[test]
fn benchmarked_dynamics_fit_output_is_bit_identical_to_the_pinned_one() {
    if let Some(case) = pinned_case("dynamics_fit_realistic.json", [20240611, 9, 1]) {
        let got = dynamics_fingerprint(&case);
        assert_eq!(got, 0xed92_5168_b7ef_2436, "now 0x{got:016x}");
    }
}
