//! Bit-identity guard: fingerprints of full rollouts (every state and action of every step,
//! and the true final measures) of each scene, pinned to the values the simulator produced
//! before it was sped up (issue 17). A speed-up that changes any simulated number in any
//! bit changes a fingerprint; a deliberate physics change must update them and say why.
//!
//! The fingerprints hold for one CPU family (x86-64 with the project's build); rapier's
//! `enhanced-determinism` makes them independent of the run and of the thread count.

use hand_sim::scripted::{open_loop_policy, sequence_names};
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
    let designed = open_loop_policy(task, sequence_names(task)[0]).unwrap();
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
            0xd04f5a07661550d2,
            0x672f3332dd127609,
            0x88749dc00b802cce,
            0x69fc491637bcef4b,
            0x0f4f5308f572b3ce,
            0x22ab8b0d466e8f21,
            0x7ade7b87c0c84ea4,
            // The validation placements (added after the others, issue 29).
            0xe039c6295eace287,
            0x289b7849ff748071,
            0xcaed51dd679e1e91,
            0x09c79ba00c6c8dbb,
            0x68d0c2c534016236,
            0xfd9e8998464f54d0,
            0x1ec32e5f4eac1580,
        ],
    );
}

#[test]
fn abacus_rollouts_are_bit_identical_to_the_pinned_ones() {
    check(
        Task::Abacus,
        &[
            0x5bf0d3d143f93035,
            0xe7af9742641dae93,
            0x69ba625ad5b65af5,
            0x0cecd9571e937240,
        ],
    );
}

#[test]
fn bottle_rollouts_are_bit_identical_to_the_pinned_ones() {
    check(
        Task::Bottle,
        &[
            0x7d543bdc3b152682,
            0xaf278da45302bd3c,
            0x8fecf46674b941b7,
            0x67a117db6210bd7c,
            0x2bf0fa09f758612c,
            0xc04ab82af53b95ad,
            // The validation placements (added after the others, issue 29).
            0xb65f064a2b7ac215,
            0x454e0b027301c41c,
            0x1fac97f54403a675,
            0xa58374cd5eb1add9,
            0xd5a83cc0fbd51419,
            0x71156881578a5e20,
        ],
    );
}
