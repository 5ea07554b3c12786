//! Properties of the KL-constrained LQG and the BADMM augmentation beyond the reference
//! vectors, and the typed errors of their public functions on bad input.

use lfd_core::badmm::{sample_policy_kl, BadmmDuals};
use lfd_core::lqg::{
    backward_pass, dual_gradient_descent, forward_pass, trajectory_kl, BadmmAugmentation,
    CostAugmentation, DualSettings, StateActionMarginals, TrajOptAugmentation,
};
use lfd_core::{LfdError, LinearDynamics, LinearGaussianController, QuadraticCost};
use proptest::prelude::*;

/// A random linear system, cost and controller of horizon `t`, built from numbers in [-1, 1].
struct System {
    t: usize,
    dx: usize,
    du: usize,
    /// A (dx x dx), B (dx x du), row-major.
    a: Vec<f64>,
    b: Vec<f64>,
    /// Q (dx x dx) SPD, R (du x du) SPD.
    q: Vec<f64>,
    r: Vec<f64>,
    controller: LinearGaussianController,
    /// Dynamics noise W = 0.1 I and x0 ~ N(x0, 0.2 I + v vᵀ).
    dynamics: LinearDynamics,
    x0_mean: Vec<f64>,
    x0_cov: Vec<f64>,
}

/// An SPD matrix L Lᵀ + s I from n*n numbers.
fn spd(vals: &[f64], n: usize, s: f64) -> Vec<f64> {
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            m[i * n + j] = (0..n)
                .map(|k| vals[i * n + k] * vals[j * n + k])
                .sum::<f64>();
        }
        m[i * n + i] += s;
    }
    m
}

fn system(t: usize, dx: usize, du: usize, v: &[f64]) -> System {
    let mut it = v.iter().copied().cycle();
    let mut take = |n: usize| -> Vec<f64> { (&mut it).take(n).collect() };
    let a: Vec<f64> = take(dx * dx).iter().map(|x| 0.9 * x / dx as f64).collect();
    let b = take(dx * du);
    let q = spd(&take(dx * dx), dx, 0.5);
    let r = spd(&take(du * du), du, 0.5);
    let gain = take(t * du * dx).iter().map(|x| 0.3 * x).collect();
    let bias = take(t * du);
    let mut cov = Vec::new();
    for _ in 0..t {
        cov.extend(spd(&take(du * du), du, 0.3));
    }
    let controller = LinearGaussianController::new(t, dx, du, gain, bias, cov).unwrap();
    let mut fm = Vec::new();
    let mut w = Vec::new();
    for _ in 0..t {
        for i in 0..dx {
            fm.extend_from_slice(&a[i * dx..(i + 1) * dx]);
            fm.extend_from_slice(&b[i * du..(i + 1) * du]);
        }
        w.extend(spd(&vec![0.0; dx * dx], dx, 0.1));
    }
    let dynamics = LinearDynamics::new(t, dx, du, fm, vec![0.0; t * dx], w).unwrap();
    let x0_mean = take(dx);
    let x0_cov = spd(&take(dx * dx), dx, 0.2);
    System {
        t,
        dx,
        du,
        a,
        b,
        q,
        r,
        controller,
        dynamics,
        x0_mean,
        x0_cov,
    }
}

/// The cost ½ xᵀQx + ½ uᵀRu at every step.
fn lqr_cost(s: &System) -> QuadraticCost {
    let d = s.dx + s.du;
    let mut h = vec![0.0; s.t * d * d];
    for step in 0..s.t {
        for i in 0..s.dx {
            for j in 0..s.dx {
                h[step * d * d + i * d + j] = s.q[i * s.dx + j];
            }
        }
        for i in 0..s.du {
            for j in 0..s.du {
                h[step * d * d + (s.dx + i) * d + s.dx + j] = s.r[i * s.du + j];
            }
        }
    }
    QuadraticCost::new(s.t, s.dx, s.du, h, vec![0.0; s.t * d], vec![0.0; s.t]).unwrap()
}

fn matmul(a: &[f64], b: &[f64], n: usize, k: usize, m: usize) -> Vec<f64> {
    let mut c = vec![0.0; n * m];
    for i in 0..n {
        for j in 0..m {
            c[i * m + j] = (0..k).map(|l| a[i * k + l] * b[l * m + j]).sum();
        }
    }
    c
}

fn transpose(a: &[f64], n: usize, m: usize) -> Vec<f64> {
    let mut t = vec![0.0; n * m];
    for i in 0..n {
        for j in 0..m {
            t[j * n + i] = a[i * m + j];
        }
    }
    t
}

/// Solves S X = Y for a small SPD S (n x n) by Gaussian elimination, Y n x m.
fn solve(s: &[f64], y: &[f64], n: usize, m: usize) -> Vec<f64> {
    let (mut a, mut x) = (s.to_vec(), y.to_vec());
    for p in 0..n {
        for i in p + 1..n {
            let f = a[i * n + p] / a[p * n + p];
            for j in 0..n {
                a[i * n + j] -= f * a[p * n + j];
            }
            for j in 0..m {
                x[i * m + j] -= f * x[p * m + j];
            }
        }
    }
    for p in (0..n).rev() {
        for j in 0..m {
            let s_: f64 = (p + 1..n).map(|k| a[p * n + k] * x[k * m + j]).sum();
            x[p * m + j] = (x[p * m + j] - s_) / a[p * n + p];
        }
    }
    x
}

/// Finite-horizon discrete-time Riccati recursion: P_{T-1} = Q, K_{T-1} = 0 and for t < T-1
/// K_t = -(R + BᵀP_{t+1}B)⁻¹ BᵀP_{t+1}A, P_t = Q + AᵀP_{t+1}(A + B K_t). Gains [T, du, dx].
fn riccati_gains(s: &System) -> Vec<f64> {
    let (dx, du) = (s.dx, s.du);
    let mut gains = vec![0.0; s.t * du * dx];
    let mut p = s.q.clone();
    for step in (0..s.t - 1).rev() {
        let bt = transpose(&s.b, dx, du);
        let btp = matmul(&bt, &p, du, dx, dx);
        let mut s_uu = matmul(&btp, &s.b, du, dx, du);
        for (x, r) in s_uu.iter_mut().zip(&s.r) {
            *x += r;
        }
        let btpa = matmul(&btp, &s.a, du, dx, dx);
        let k: Vec<f64> = solve(&s_uu, &btpa, du, dx).iter().map(|v| -v).collect();
        let mut acl = s.a.clone();
        for (x, y) in acl.iter_mut().zip(matmul(&s.b, &k, dx, du, dx)) {
            *x += y;
        }
        let at = transpose(&s.a, dx, dx);
        let mut next = matmul(&matmul(&at, &p, dx, dx, dx), &acl, dx, dx, dx);
        for (x, q) in next.iter_mut().zip(&s.q) {
            *x += q;
        }
        p = next;
        gains[step * du * dx..(step + 1) * du * dx].copy_from_slice(&k);
    }
    gains
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

fn dims() -> impl Strategy<Value = (usize, usize, usize, Vec<f64>)> {
    (2usize..6, 1usize..5, 1usize..4).prop_flat_map(|(t, dx, du)| {
        (
            Just(t),
            Just(dx),
            Just(du),
            prop::collection::vec(-1.0f64..1.0, 400),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// With a tiny KL multiplier the cost dominates the KL term and the gains are the
    /// Riccati gains; the η search with a huge KL budget lands there too.
    #[test]
    fn loose_kl_bound_gives_riccati_gains((t, dx, du, v) in dims()) {
        let s = system(t, dx, du, &v);
        let cost = lqr_cost(&s);
        let aug = TrajOptAugmentation::new(&cost, &s.controller, 0.0).unwrap();
        let expected = riccati_gains(&s);
        let scale = expected.iter().fold(1.0f64, |m, x| m.max(x.abs()));
        let r = backward_pass(&s.dynamics, &aug, 1e-10, 0).unwrap();
        prop_assert!(max_abs_diff(r.controller.gains(), &expected) <= 1e-6 * scale);
        let settings = DualSettings { base_kl_step: 1e12, ..DualSettings::default() };
        let dgd = dual_gradient_descent(&s.dynamics, &s.x0_mean, &s.x0_cov, &aug, &s.controller, &settings, 0).unwrap();
        prop_assert!(!dgd.converged);
        prop_assert!(max_abs_diff(dgd.controller.gains(), &expected) <= 1e-5 * scale);
    }

    /// Every Σ̂_t of the forward pass is symmetric and positive definite.
    #[test]
    fn forward_covariances_are_spd((t, dx, du, v) in dims()) {
        let s = system(t, dx, du, &v);
        let m = forward_pass(&s.controller, &s.dynamics, &s.x0_mean, &s.x0_cov).unwrap();
        let d = dx + du;
        for step in 0..t {
            let c = m.covariance_at(step);
            let scale = c.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            for i in 0..d {
                for j in 0..d {
                    prop_assert!((c[i * d + j] - c[j * d + i]).abs() <= 1e-12 * scale);
                }
            }
            let mut r = vec![0.0; d * d];
            prop_assert!(lfd_core::linalg::cholesky_upper(c, d, &mut r).is_ok(), "step {} not PD", step);
        }
    }

    /// BADMM augmentation with ν = 0 and λ = 0 is the trajectory-optimisation one.
    #[test]
    fn badmm_with_zero_weights_is_trajopt((t, dx, du, v) in dims(), max_ent in 0.0f64..1.0, eta in 0.01f64..10.0) {
        let s = system(t, dx, du, &v);
        let cost = lqr_cost(&s);
        let policy = LinearGaussianController::open_loop(t, dx, &vec![0.3; du], 0.5).unwrap();
        let duals = BadmmDuals::new(t, dx, du, 0.0).unwrap();
        let badmm = BadmmAugmentation::new(&cost, &s.controller, &policy, &duals, max_ent).unwrap();
        let trajopt = TrajOptAugmentation::new(&cost, &s.controller, max_ent).unwrap();
        let d = dx + du;
        let (mut h1, mut g1) = (vec![0.0; t * d * d], vec![0.0; t * d]);
        let (mut h2, mut g2) = (h1.clone(), g1.clone());
        badmm.augment(eta, &mut h1, &mut g1);
        trajopt.augment(eta, &mut h2, &mut g2);
        let hs = h2.iter().fold(1.0f64, |m, x| m.max(x.abs()));
        prop_assert!(max_abs_diff(&h1, &h2) <= 1e-13 * hs);
        prop_assert!(max_abs_diff(&g1, &g2) <= 1e-13 * hs);
        for step in 0..t {
            prop_assert_eq!(badmm.value_multiplier(eta, step), 1.0);
        }
    }
}

fn small() -> System {
    let v: Vec<f64> = (0..400)
        .map(|i| ((i * 37 % 101) as f64 / 50.0) - 1.0)
        .collect();
    system(4, 3, 2, &v)
}

#[test]
fn non_finite_input_is_rejected() {
    let s = small();
    let mut x0 = s.x0_mean.clone();
    x0[1] = f64::NAN;
    let e = forward_pass(&s.controller, &s.dynamics, &x0, &s.x0_cov).unwrap_err();
    assert!(matches!(e, LfdError::NonFinite { index: 1, .. }), "{e}");
    let cost = lqr_cost(&s);
    let aug = TrajOptAugmentation::new(&cost, &s.controller, 0.0).unwrap();
    let e = backward_pass(&s.dynamics, &aug, f64::INFINITY, 0).unwrap_err();
    assert!(matches!(e, LfdError::InvalidParameter { .. }), "{e}");
}

#[test]
fn wrong_shapes_are_rejected() {
    let s = small();
    let other = LinearGaussianController::open_loop(s.t + 1, s.dx, &vec![0.0; s.du], 1.0).unwrap();
    let e = forward_pass(&other, &s.dynamics, &s.x0_mean, &s.x0_cov).unwrap_err();
    assert!(matches!(e, LfdError::Shape { .. }), "{e}");
    let e = forward_pass(&s.controller, &s.dynamics, &s.x0_mean[1..], &s.x0_cov).unwrap_err();
    assert!(matches!(e, LfdError::Shape { .. }), "{e}");
    let cost = lqr_cost(&s);
    let e = TrajOptAugmentation::new(&cost, &other, 0.0).err().unwrap();
    assert!(matches!(e, LfdError::Shape { .. }), "{e}");
    let e = StateActionMarginals::new(s.t, s.dx, s.du, vec![0.0; 3], vec![]).unwrap_err();
    assert!(matches!(e, LfdError::Shape { .. }), "{e}");
}

#[test]
fn non_spd_covariances_are_rejected() {
    let s = small();
    let mut x0_cov = s.x0_cov.clone();
    x0_cov[0] = -1.0;
    let e = forward_pass(&s.controller, &s.dynamics, &s.x0_mean, &x0_cov).unwrap_err();
    assert!(matches!(e, LfdError::NotPositiveDefinite { .. }), "{e}");
    let (n, t, dx, du) = (2, s.t, s.dx, s.du);
    let mut pol_cov = vec![0.0; t * du * du];
    for step in 0..t {
        pol_cov[step * du * du] = if step == 2 { -0.5 } else { 0.5 };
        pol_cov[step * du * du + du + 1] = 0.5;
    }
    let e = sample_policy_kl(
        &s.controller,
        n,
        &vec![0.0; n * t * dx],
        &vec![0.0; n * t * du],
        &pol_cov,
    )
    .unwrap_err();
    assert!(matches!(e, LfdError::NotPositiveDefinite { .. }), "{e}");
}

/// A cost whose action block stays indefinite for every η below 1e16 exhausts the retries.
#[test]
fn eta_limit_names_condition_and_step() {
    let s = small();
    let mut cost = lqr_cost(&s);
    let d = s.dx + s.du;
    for step in 0..s.t {
        cost.hessian[step * d * d + s.dx * d + s.dx] = -1e22;
    }
    let aug = TrajOptAugmentation::new(&cost, &s.controller, 0.0).unwrap();
    let e = backward_pass(&s.dynamics, &aug, 1.0, 3).unwrap_err();
    match e {
        LfdError::EtaLimit {
            condition,
            step,
            eta,
            ..
        } => {
            assert_eq!((condition, step), (3, s.t - 1));
            assert!(eta >= 1e16);
        }
        other => panic!("expected EtaLimit, got {other}"),
    }
}

#[test]
fn trajectory_kl_keeps_its_digits_under_a_huge_state_marginal() {
    // dX = 2, dU = 1, T = 1: the controllers' gains are 1 and 1 + ε with ε = 2⁻³³, they share
    // Σ = 1, and the state marginal has variance s = 2⁶⁶ ≈ 7e19 on both coordinates (what
    // fitted dynamics that grow over a long horizon give). Every number is exact in f64, and
    // the exact KL is ½ ε² s = 0.5. The expansion into quadratic forms of the marginal
    // (the reference's `traj_distr_kl`) rounds (1 + ε)² - 1 to 2ε and returns 1.0.
    let (s, gain, eps) = (2f64.powi(66), 1.0, 2f64.powi(-33));
    let prev =
        LinearGaussianController::new(1, 2, 1, vec![gain, 0.0], vec![0.0], vec![1.0]).unwrap();
    let new = LinearGaussianController::new(1, 2, 1, vec![gain + eps, 0.0], vec![0.0], vec![1.0])
        .unwrap();
    let kn = gain + eps;
    // Σ̂ = [[S, S Knᵀ], [Kn S, Kn S Knᵀ + Σ]] with S = s I.
    let covariance = vec![s, 0.0, s * kn, 0.0, s, 0.0, s * kn, 0.0, kn * s * kn + 1.0];
    let marginals = StateActionMarginals::new(1, 2, 1, vec![0.0; 3], covariance).unwrap();
    let kl = trajectory_kl(&marginals, &new, &prev).unwrap();
    assert!((kl.total - 0.5).abs() < 1e-9, "{kl:?}");
    // And the KL of a controller to itself is 0 under the same marginal.
    let same = trajectory_kl(&marginals, &new, &new).unwrap();
    assert!(same.total.abs() < 1e-9, "{same:?}");
}
