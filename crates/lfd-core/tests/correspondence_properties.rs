//! Properties of the correspondence weights and the LfD cost beyond the reference vectors,
//! and typed errors for bad input to the public functions of those modules and the fits.

use lfd_core::correspondence::{correspondence_weights, CorrespondenceMode, CorrespondenceOptions};
use lfd_core::demo_targets::DemoTargets;
use lfd_core::dynamics_fit::{fit_dynamics_least_squares, DynamicsPriorGmm, GmmPriorConfig};
use lfd_core::gaussian::gaussian_kl;
use lfd_core::gmm::{Gmm, GmmInit};
use lfd_core::joint_gaussian_fit::{gauss_fit_joint_prior, NiwPrior, Regulariser};
use lfd_core::lfd_cost::lfd_cost;
use lfd_core::trajectory_batch::TrajectoryBatch;
use lfd_core::{LfdError, StateLayout};
use proptest::prelude::*;

/// A random SPD k x k matrix A Aᵀ + scale I.
fn spd(entries: &[f64], k: usize, scale: f64) -> Vec<f64> {
    let mut m = vec![0.0; k * k];
    for i in 0..k {
        for j in 0..k {
            m[i * k + j] = (0..k)
                .map(|l| entries[i * k + l] * entries[j * k + l])
                .sum::<f64>();
        }
        m[i * k + i] += scale;
    }
    m
}

/// C controllers and D demonstrations over T steps in dimension k from random numbers.
struct Problem {
    controllers: usize,
    means: Vec<f64>,
    covs: Vec<f64>,
    targets: DemoTargets,
}

fn problem(t: usize, c: usize, d: usize, k: usize, spread: f64, seed: &[f64]) -> Problem {
    let mut next = seed.iter().cycle().copied();
    let mut take = |n: usize| -> Vec<f64> { (0..n).map(|_| next.next().unwrap()).collect() };
    let means: Vec<f64> = take(t * c * k).iter().map(|v| v * spread).collect();
    let mut covs = Vec::new();
    for _ in 0..t * c {
        covs.extend(spd(&take(k * k), k, 0.2));
    }
    let demo_means: Vec<f64> = take(t * d * k).iter().map(|v| v * spread).collect();
    let mut demo_covs = Vec::new();
    for _ in 0..d {
        demo_covs.extend(spd(&take(k * k), k, 0.2));
    }
    Problem {
        controllers: c,
        means,
        covs,
        targets: DemoTargets::new(t, d, k, demo_means, demo_covs).unwrap(),
    }
}

proptest! {
    #[test]
    fn bound_never_increases_between_sweeps(
        seed in prop::collection::vec(-1.0f64..1.0, 200),
        c in 1usize..4, d in 1usize..4, spread in 0.1f64..20.0,
    ) {
        let p = problem(3, c, d, 2, spread, &seed);
        let r = correspondence_weights(&p.means, &p.covs, p.controllers, &p.targets,
            &CorrespondenceOptions::default()).unwrap();
        for trace in &r.bound_per_sweep {
            for w in trace.windows(2) {
                prop_assert!(w[1] <= w[0] + 1e-9 * w[0].abs().max(1.0), "{trace:?}");
            }
        }
        for tj in 0..3 * c {
            let s: f64 = r.normalised[tj * d..(tj + 1) * d].iter().sum();
            prop_assert!((s - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn one_demonstration_takes_all_weight(
        seed in prop::collection::vec(-1.0f64..1.0, 100), c in 1usize..4,
    ) {
        let p = problem(2, c, 1, 2, 3.0, &seed);
        let r = correspondence_weights(&p.means, &p.covs, p.controllers, &p.targets,
            &CorrespondenceOptions::default()).unwrap();
        for w in &r.normalised {
            prop_assert!((w - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn a_controller_equal_to_a_demonstration_gets_its_weight(
        seed in prop::collection::vec(-1.0f64..1.0, 200), d in 2usize..4, chosen in 0usize..4,
    ) {
        let chosen = chosen % d;
        // Demonstrations far apart; the single controller equals demonstration `chosen`.
        let mut p = problem(2, 1, d, 2, 1.0, &seed);
        let k = 2;
        let mut means = Vec::new();
        let mut demo_means = Vec::new();
        for t in 0..2 {
            for i in 0..d {
                demo_means.extend([10.0 * i as f64 + t as f64, -5.0 * i as f64]);
            }
            means.extend_from_slice(&demo_means[(t * d + chosen) * k..(t * d + chosen + 1) * k]);
        }
        let demo_covs: Vec<f64> = (0..d).flat_map(|i| p.targets.covariance(i).to_vec()).collect();
        p.targets = DemoTargets::new(2, d, k, demo_means, demo_covs.clone()).unwrap();
        let covs: Vec<f64> = (0..2).flat_map(|_| demo_covs[chosen * 4..chosen * 4 + 4].to_vec()).collect();
        let r = correspondence_weights(&means, &covs, 1, &p.targets,
            &CorrespondenceOptions::default()).unwrap();
        for t in 0..2 {
            prop_assert!(r.normalised_at(t, 0)[chosen] > 0.99, "{:?}", r.normalised_at(t, 0));
            prop_assert!(r.kl[t * d + chosen].abs() < 1e-10);
        }
    }

    #[test]
    fn huge_kls_give_finite_weights(scale in 1e3f64..1e5, c in 1usize..4, d in 2usize..4) {
        // Means far apart in units of unit covariances: KLs between 1e3 and ~1e5.
        let k = 1;
        let means: Vec<f64> = (0..c).map(|j| (2.0 * scale).sqrt() * (j as f64 + 1.0)).collect();
        let covs = vec![1.0; c];
        let demo_means: Vec<f64> = (0..d).map(|i| -(2.0 * scale).sqrt() * i as f64).collect();
        let targets = DemoTargets::new(1, d, k, demo_means, vec![1.0; d]).unwrap();
        let r = correspondence_weights(&means, &covs, c, &targets,
            &CorrespondenceOptions::default()).unwrap();
        prop_assert!(r.kl.iter().all(|v| *v >= 1e3 && v.is_finite()));
        prop_assert!(r.normalised.iter().all(|w| w.is_finite() && *w >= 0.0));
        prop_assert!(r.log_weights.iter().all(|w| w.is_finite()));
        prop_assert!(r.bound_per_sweep[0].iter().all(|b| b.is_finite()));
        for j in 0..c {
            let s: f64 = r.normalised_at(0, j).iter().sum();
            prop_assert!((s - 1.0).abs() < 1e-12);
            // All weight on the nearest demonstration (index 0).
            prop_assert!(r.normalised_at(0, j)[0] > 1.0 - 1e-12);
        }
    }

    #[test]
    fn lfd_cost_expansion_equals_the_direct_formula(
        seed in prop::collection::vec(-1.0f64..1.0, 120),
        x in prop::collection::vec(-2.0f64..2.0, 11),
        u in prop::collection::vec(-2.0f64..2.0, 3),
        w0 in 0.0f64..1.0, penalty in 0.0f64..2.0,
    ) {
        // Layout: 2 pressures, 2 rates, 1 marker (3 + 3), 1 mount; dU = 2 ... dX = 11.
        let layout = StateLayout::soft_hand(2, vec!["m".into()], 1).unwrap();
        let (dx, du) = (layout.state_dim(), layout.action_dim());
        prop_assert_eq!(dx, 11);
        let p = problem(1, 1, 2, 6, 1.0, &seed);
        let weights = [w0, 1.0 - w0];
        let cost = lfd_cost(&layout, &p.targets, &weights, penalty).unwrap();
        let mut y = x.clone();
        y.extend_from_slice(&u[..du]);
        let r = layout.object_range();
        let mut direct = 0.5 * penalty * u[..du].iter().map(|v| v * v).sum::<f64>();
        for (i, w) in weights.iter().enumerate() {
            let diff: Vec<f64> = (0..6).map(|a| x[r.start + a] - p.targets.mean(0, i)[a]).collect();
            let prec = p.targets.precision(i);
            let q: f64 = (0..6).map(|a| (0..6).map(|b| diff[a] * prec[a * 6 + b] * diff[b]).sum::<f64>()).sum();
            direct += w * 0.5 * q;
        }
        let expanded = cost.evaluate(0, &y);
        prop_assert!((expanded - direct).abs() <= 1e-9 * direct.abs().max(1.0), "{expanded} vs {direct}");
    }
}

#[test]
fn oracle_mode_follows_the_given_assignment() {
    let seed: Vec<f64> = (0..97)
        .map(|i| ((i * 37) % 19) as f64 / 9.5 - 1.0)
        .collect();
    let p = problem(2, 2, 3, 2, 2.0, &seed);
    let options = CorrespondenceOptions {
        mode: CorrespondenceMode::Oracle {
            demo_of_controller: vec![2, 0],
        },
        ..CorrespondenceOptions::default()
    };
    let r = correspondence_weights(&p.means, &p.covs, 2, &p.targets, &options).unwrap();
    for t in 0..2 {
        assert_eq!(r.normalised_at(t, 0), &[0.0, 0.0, 1.0]);
        assert_eq!(r.normalised_at(t, 1), &[1.0, 0.0, 0.0]);
        assert_eq!(r.sweeps[t], 0);
        assert!(r.bound_per_sweep[t][0].is_finite());
    }
    let bad = CorrespondenceOptions {
        mode: CorrespondenceMode::Oracle {
            demo_of_controller: vec![3, 0],
        },
        ..CorrespondenceOptions::default()
    };
    assert!(matches!(
        correspondence_weights(&p.means, &p.covs, 2, &p.targets, &bad),
        Err(LfdError::InvalidParameter { .. })
    ));
}

#[test]
fn non_finite_inputs_are_typed_errors() {
    let seed: Vec<f64> = (0..50).map(|i| (i as f64 * 0.37).sin()).collect();
    let p = problem(1, 1, 1, 2, 1.0, &seed);
    let mut means = p.means.clone();
    means[1] = f64::NAN;
    assert!(matches!(
        correspondence_weights(
            &means,
            &p.covs,
            1,
            &p.targets,
            &CorrespondenceOptions::default()
        ),
        Err(LfdError::NonFinite { .. })
    ));
    assert!(matches!(
        gaussian_kl(&[f64::INFINITY], &[1.0], &[0.0], &[1.0]),
        Err(LfdError::NonFinite { .. })
    ));
    assert!(matches!(
        DemoTargets::new(1, 1, 1, vec![f64::NAN], vec![1.0]),
        Err(LfdError::NonFinite { .. })
    ));
    let layout = StateLayout::soft_hand(1, vec!["m".into()], 0).unwrap();
    let targets = DemoTargets::new(1, 1, 6, vec![0.0; 6], spd(&[0.0; 36], 6, 1.0)).unwrap();
    assert!(matches!(
        lfd_cost(&layout, &targets, &[f64::NAN], 0.0),
        Err(LfdError::NonFinite { .. })
    ));
    assert!(matches!(
        Gmm::fit(&[0.0, f64::NAN, 1.0, 2.0], 1, 2, GmmInit::Seeded(1), 10),
        Err(LfdError::NonFinite { .. })
    ));
    assert!(matches!(
        TrajectoryBatch::new(1, 1, 1, 1, vec![f64::NAN], vec![0.0]),
        Err(LfdError::NonFinite { .. })
    ));
    let prior = NiwPrior {
        m: f64::NAN,
        ..NiwPrior::none(2)
    };
    assert!(matches!(
        gauss_fit_joint_prior(
            &[1.0, 2.0, 3.0, 4.0],
            &[0.5, 0.5],
            &prior,
            1,
            Regulariser::Matrix(&[0.0; 4])
        ),
        Err(LfdError::NonFinite { .. })
    ));
}

#[test]
fn wrong_shapes_are_typed_errors() {
    let seed: Vec<f64> = (0..50).map(|i| (i as f64 * 0.37).cos()).collect();
    let p = problem(1, 2, 1, 2, 1.0, &seed);
    assert!(matches!(
        correspondence_weights(
            &p.means[..3],
            &p.covs,
            2,
            &p.targets,
            &CorrespondenceOptions::default()
        ),
        Err(LfdError::Shape { .. })
    ));
    let layout = StateLayout::soft_hand(1, vec!["m".into(), "n".into()], 0).unwrap();
    let targets = DemoTargets::new(1, 1, 6, vec![0.0; 6], spd(&[0.0; 36], 6, 1.0)).unwrap();
    assert!(matches!(
        lfd_cost(&layout, &targets, &[1.0], 0.0),
        Err(LfdError::Shape { .. })
    ));
    assert!(matches!(
        Gmm::fit(&[0.0, 1.0, 2.0], 2, 1, GmmInit::Seeded(1), 10),
        Err(LfdError::Shape { .. })
    ));
    assert!(matches!(
        gauss_fit_joint_prior(
            &[1.0, 2.0, 3.0],
            &[0.5, 0.5],
            &NiwPrior::none(2),
            1,
            Regulariser::Matrix(&[0.0; 4])
        ),
        Err(LfdError::Shape { .. })
    ));
    let one = TrajectoryBatch::new(1, 3, 1, 1, vec![0.0; 3], vec![0.0; 3]).unwrap();
    assert!(matches!(
        fit_dynamics_least_squares(&one, 1e-6),
        Err(LfdError::Shape { .. })
    ));
    let mut prior = DynamicsPriorGmm::new(GmmPriorConfig::default()).unwrap();
    assert!(matches!(
        prior.update(&one, GmmInit::Assignment(&[0])),
        Err(LfdError::Shape { .. })
    ));
}

#[test]
fn non_spd_covariances_are_typed_errors() {
    assert!(matches!(
        DemoTargets::new(1, 1, 2, vec![0.0; 2], vec![1.0, 2.0, 2.0, 1.0]),
        Err(LfdError::NotPositiveDefinite { .. })
    ));
    let targets = DemoTargets::new(1, 1, 2, vec![0.0; 2], vec![1.0, 0.0, 0.0, 1.0]).unwrap();
    assert!(matches!(
        correspondence_weights(
            &[0.0; 2],
            &[1.0, 0.0, 0.0, -1.0],
            1,
            &targets,
            &CorrespondenceOptions::default()
        ),
        Err(LfdError::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        Gmm::from_parameters(1, 10, vec![0.0], vec![-1.0], vec![0.0]),
        Err(LfdError::NotPositiveDefinite { .. })
    ));
    // Identical points and no prior: Σ₁₁ = 0 is not positive definite.
    assert!(matches!(
        gauss_fit_joint_prior(
            &[1.0, 2.0, 1.0, 2.0],
            &[0.5, 0.5],
            &NiwPrior::none(2),
            1,
            Regulariser::Matrix(&[0.0; 4])
        ),
        Err(LfdError::NotPositiveDefinite { .. })
    ));
}

#[test]
fn least_squares_recovers_a_noise_free_linear_system() {
    // x' = 0.5 x + 2 u + 1 on 4 trajectories of 3 steps with distinct (x, u).
    let (n, t) = (4, 3);
    let mut xs = Vec::new();
    let mut us = Vec::new();
    for i in 0..n {
        let mut x = i as f64 - 1.5;
        for s in 0..t {
            let u = ((i * 7 + s * 3) % 5) as f64 - 2.0;
            xs.push(x);
            us.push(u);
            x = 0.5 * x + 2.0 * u + 1.0;
        }
    }
    let batch = TrajectoryBatch::new(n, t, 1, 1, xs, us).unwrap();
    let fit = fit_dynamics_least_squares(&batch, 1e-10).unwrap();
    for s in 0..t - 1 {
        let f = fit.matrix_at(s);
        assert!(
            (f[0] - 0.5).abs() < 1e-6 && (f[1] - 2.0).abs() < 1e-6,
            "{f:?}"
        );
        assert!((fit.offset_at(s)[0] - 1.0).abs() < 1e-6);
    }
}

#[test]
fn seeded_gmm_is_deterministic_and_em_separates_clusters() {
    let mut pts = Vec::new();
    for i in 0..40 {
        let c = if i % 2 == 0 { -5.0 } else { 5.0 };
        pts.extend([
            c + (i as f64 * 0.7).sin() * 0.3,
            c + (i as f64 * 1.3).cos() * 0.3,
        ]);
    }
    let a = Gmm::fit(&pts, 2, 2, GmmInit::Seeded(7), 100).unwrap();
    let b = Gmm::fit(&pts, 2, 2, GmmInit::Seeded(7), 100).unwrap();
    assert_eq!(a, b);
    assert!((a.mass().iter().sum::<f64>() - 1.0).abs() < 1e-12);
    // From an assignment with every fourth label wrong, EM finds the two clusters.
    let labels: Vec<usize> = (0..40)
        .map(|i| if i % 4 == 3 { 1 - i % 2 } else { i % 2 })
        .collect();
    let g = Gmm::fit(&pts, 2, 2, GmmInit::Assignment(&labels), 100).unwrap();
    let mut centres: Vec<f64> = g.means().chunks(2).map(|m| m[0]).collect();
    centres.sort_by(f64::total_cmp);
    assert!(
        (centres[0] + 5.0).abs() < 0.5 && (centres[1] - 5.0).abs() < 0.5,
        "{centres:?}"
    );
    assert!(g.mass().iter().all(|m| (m - 0.5).abs() < 0.05));
}
