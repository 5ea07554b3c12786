//! Bit-identity guard: fingerprints of full rollouts (every state and action of every step,
//! and the true final measures) of each scene, pinned to the values the simulator produces
//! with its default physics (re-pinned when the default became one solver iteration per
//! step, issue 28). A speed-up that changes any simulated number in any bit changes a
//! fingerprint; a deliberate physics change must update them and say why.
//!
//! The fingerprints hold for one CPU family (x86-64 with the project's build); rapier's
//! `enhanced-determinism` makes them independent of the run and of the thread count.

use hand_sim::scripted::Sequence;
use hand_sim::{HandParams, Scene, Task};
use lfd_core::{Environment, Policy};

/// Actions u_t = 2 n_t - 0.1 x_t[i]: random valve openings that also read the state, so that
/// a change in any observed number feeds back into the trajectory.
struct NoisyFeedback;

impl Policy for NoisyFeedback {
    fn act(&self, _t: usize, state: &[f64], noise: &[f64], action: &mut [f64]) {
        for (i, (a, n)) in action.iter_mut().zip(noise).enumerate() {
            *a = 2.0 * n - 0.1 * state[i];
        }
    }
}

/// FNV-1a (64 bit) over the bit patterns of `values`, folded into `hash`.
fn fnv1a(mut hash: u64, values: impl IntoIterator<Item = f64>) -> u64 {
    for v in values {
        for byte in v.to_bits().to_le_bytes() {
            hash ^= u64::from(byte);
            hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    hash
}

/// The fingerprint of one rollout: its states, actions and true final measures.
fn fingerprint(scene: &Scene, condition: usize, policy: &dyn Policy, seed: u64) -> u64 {
    let (sample, measures) = scene.rollout_measured(condition, policy, seed).unwrap();
    let hash = fnv1a(0xcbf2_9ce4_8422_2325, sample.states().iter().copied());
    let hash = fnv1a(hash, sample.actions().iter().copied());
    fnv1a(hash, measures.values().copied())
}

/// Fingerprints of `task`: its first hand-designed sequence at every condition (seed 1),
/// then the noisy feedback policy at condition 0 (seed 7).
fn task_fingerprints(task: Task) -> Vec<u64> {
    let scene = Scene::new(task, HandParams::default()).unwrap();
    let designed = Sequence::of_task(task)[0].policy().unwrap();
    let mut out: Vec<u64> = (0..scene.conditions().len())
        .map(|c| fingerprint(&scene, c, &designed, 1))
        .collect();
    out.push(fingerprint(&scene, 0, &NoisyFeedback, 7));
    out
}

fn check(task: Task, expected: &[u64]) {
    let got = task_fingerprints(task);
    let shown: Vec<String> = got.iter().map(|h| format!("0x{h:016x}")).collect();
    assert_eq!(
        got,
        expected,
        "{} rollouts changed; now [{}]",
        task.name(),
        shown.join(", ")
    );
}

#[test]
fn valve_rollouts_are_bit_identical_to_the_pinned_ones() {
    check(
        Task::Valve,
        &[
            0x4a36d9807365ca54,
            0x672f3332dd127609,
            0x03540e87cadba4e7,
            0xd17d5af1a625c024,
            0x9b3d4fd706caff8c,
            0xa59d31d73a89e3c7,
            0x7ade7b87c0c84ea4,
            // The validation placements (added after the others, issue 29).
            0x171fc5f36898dccc,
            0x0bc628caf61f44d5,
            0x90ece47c2869d1ac,
            0xf0799164828bc006,
            0x9e2325759e5b3631,
            0xfd9e8998464f54d0,
            // The extra training placements (after the validation ones, issue 29).
            0x316b6de2c98dc5c8,
            0xdbd165bf41bd2090,
            0x57bbe46793fae48d,
            0xaf68df02f66dbcfa,
            // extra_e and extra_f (appended later, so the others keep their indices).
            0x30fee13f1756d99b,
            0xfcb9c810e010a0bd,
            // The noisy feedback policy at condition 0.
            0xe13d99edaac78d0f,
        ],
    );
}

#[test]
fn abacus_rollouts_are_bit_identical_to_the_pinned_ones() {
    check(
        Task::Abacus,
        &[
            0xadf3c9d901e1732b,
            0x72d69ed580e4a36c,
            0x07b3a82dce198736,
            0x174f0a58dcf3e8f6,
        ],
    );
}

#[test]
fn bottle_rollouts_are_bit_identical_to_the_pinned_ones() {
    check(
        Task::Bottle,
        &[
            0x0dae72810e43b682,
            0x12f1b6b3dfb01ac6,
            0x7b678118d8d29111,
            0x5bb6482aee1c98f3,
            0xffd096f8a191d200,
            0xcc68e32299a1882e,
            // The validation placements (added after the others, issue 29).
            0x1bfc8c76521251cd,
            0xaa70c78466dee5ce,
            0xd4e743c071621785,
            0xad0369e1f493e151,
            0x811e7c0d92a8f7f0,
            0xc25af602f3142a0d,
        ],
    );
}
