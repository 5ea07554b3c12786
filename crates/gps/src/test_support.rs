//! Small hand-made problems for the steps' unit tests, and independent scalar formulas to
//! check them against: a 1-D state and a 1-D action, so that every expectation is a line of
//! arithmetic instead of a call into the numerics under test.

use lfd_core::dynamics_fit::GmmPriorConfig;
use lfd_core::trajectory_batch::TrajectoryBatch;
use lfd_core::{LinearDynamics, LinearGaussianController, QuadraticCost, Sample};

use crate::condition::ConditionState;
use crate::demo_selection::ConditionCost;
use crate::dynamics::ConditionModel;
use crate::settings::TrajectorySettings;

/// The environment's and the learner's error in the tests (no step here fails with them).
pub type NoError = std::fmt::Error;

/// A small mixture prior: two clusters at most, so that a handful of samples fits it.
pub fn small_prior() -> GmmPriorConfig {
    GmmPriorConfig {
        min_samples_per_cluster: 4,
        max_clusters: 2,
        max_samples: 20,
        strength: 1.0,
        max_iterations: 50,
    }
}

/// Condition `index` sampling with `controller`, ν_t = `policy_weight`.
pub fn condition(
    index: usize,
    controller: LinearGaussianController,
    policy_weight: f64,
) -> ConditionState {
    ConditionState::new(
        index,
        format!("c{index}"),
        controller,
        policy_weight,
        &small_prior(),
    )
    .unwrap()
}

/// The scalar controller u_t = K_t x + k_t + e_t, e_t ~ N(0, var_t), one entry per step.
pub fn scalar_controller(gain: &[f64], bias: &[f64], var: &[f64]) -> LinearGaussianController {
    LinearGaussianController::new(gain.len(), 1, 1, gain.to_vec(), bias.to_vec(), var.to_vec())
        .unwrap()
}

/// The open-loop scalar controller u_t = k + e_t, e_t ~ N(0, var), over `horizon` steps.
pub fn open_loop(horizon: usize, bias: f64, var: f64) -> LinearGaussianController {
    LinearGaussianController::open_loop(horizon, 1, &[bias], var).unwrap()
}

/// Scalar dynamics x' = a x + b u + f + w, w ~ N(0, noise), the same at every step.
#[derive(Debug, Clone, Copy)]
pub struct Scalar {
    pub a: f64,
    pub b: f64,
    pub f: f64,
    pub noise: f64,
}

impl Scalar {
    pub fn dynamics(&self, horizon: usize) -> LinearDynamics {
        LinearDynamics::new(
            horizon,
            1,
            1,
            [self.a, self.b].repeat(horizon),
            vec![self.f; horizon],
            vec![self.noise; horizon],
        )
        .unwrap()
    }

    /// The state marginals (mean m_t, variance s_t) of x_t under `controller` from
    /// x_0 ~ N(m0, s0): m' = a m + b (K m + k) + f, s' = (a + b K)² s + b² Σ + noise.
    pub fn marginals(
        &self,
        controller: &LinearGaussianController,
        (m0, s0): (f64, f64),
    ) -> Vec<(f64, f64)> {
        let mut out = Vec::with_capacity(controller.horizon());
        let (mut m, mut s) = (m0, s0);
        for t in 0..controller.horizon() {
            out.push((m, s));
            let (k, b, var) = gain_bias_var(controller, t);
            let closed = self.a + self.b * k;
            m = self.a * m + self.b * (k * m + b) + self.f;
            s = closed * closed * s + self.b * self.b * var + self.noise;
        }
        out
    }

    /// Σ_t E[ℓ_t(x_t, u_t)] of `controller` under the quadratic cost
    /// ℓ(x, u) = ½ q (x - target)² + ½ r u² (see [`tracking_cost`]).
    pub fn expected_cost(
        &self,
        controller: &LinearGaussianController,
        x0: (f64, f64),
        (q, target, r): (f64, f64, f64),
    ) -> f64 {
        self.marginals(controller, x0)
            .iter()
            .enumerate()
            .map(|(t, &(m, s))| {
                let (k, b, var) = gain_bias_var(controller, t);
                let mu = k * m + b;
                let su = k * k * s + var;
                0.5 * q * (s + (m - target).powi(2)) + 0.5 * r * (su + mu * mu)
            })
            .sum()
    }

    /// The KL of `new` to `anchor` as trajectory distributions under these dynamics: at each
    /// step E_{x ~ p_new}[KL(new(u|x) ‖ anchor(u|x))], summed over t.
    pub fn trajectory_kl(
        &self,
        new: &LinearGaussianController,
        anchor: &LinearGaussianController,
        x0: (f64, f64),
    ) -> f64 {
        self.kl_per_step(new, anchor, x0).iter().sum()
    }

    /// E_{x ~ p_new}[KL(new(u|x) ‖ anchor(u|x))] at every step.
    pub fn kl_per_step(
        &self,
        new: &LinearGaussianController,
        anchor: &LinearGaussianController,
        x0: (f64, f64),
    ) -> Vec<f64> {
        self.marginals(new, x0)
            .iter()
            .enumerate()
            .map(|(t, &(m, s))| conditional_kl(new, anchor, t, (m, s)))
            .collect()
    }
}

/// (K_t, k_t, Σ_t) of a scalar controller.
pub fn gain_bias_var(c: &LinearGaussianController, t: usize) -> (f64, f64, f64) {
    (c.gain(t)[0], c.bias(t)[0], c.covariance(t)[0])
}

/// E_{x ~ N(m, s)}[KL(N(K x + k, σ²) ‖ N(K' x + k', σ'²))] of two scalar controllers at step t:
/// ½ (σ²/σ'² - 1 + ln(σ'²/σ²) + ((ΔK m + Δk)² + ΔK² s)/σ'²).
pub fn conditional_kl(
    p: &LinearGaussianController,
    q: &LinearGaussianController,
    t: usize,
    (m, s): (f64, f64),
) -> f64 {
    let (kp, bp, vp) = gain_bias_var(p, t);
    let (kq, bq, vq) = gain_bias_var(q, t);
    let (dk, db) = (kp - kq, bp - bq);
    0.5 * (vp / vq - 1.0 + (vq / vp).ln() + ((dk * m + db).powi(2) + dk * dk * s) / vq)
}

/// ℓ_t(x, u) = ½ q (x - target)² + ½ r u² over y = [x; u] at every step.
pub fn tracking_cost(horizon: usize, q: f64, target: f64, r: f64) -> QuadraticCost {
    QuadraticCost::new(
        horizon,
        1,
        1,
        [q, 0.0, 0.0, r].repeat(horizon),
        [-q * target, 0.0].repeat(horizon),
        vec![0.5 * q * target * target; horizon],
    )
    .unwrap()
}

/// A condition's cost as the LfD step would leave it (no correspondence weights needed).
pub fn condition_cost(cost: QuadraticCost, mean_cost: f64) -> ConditionCost {
    ConditionCost {
        weights: Vec::new(),
        cost,
        mean_cost,
    }
}

/// A condition's model: `dynamics`, x_0 ~ N(m0, s0), and `states` [N, T] as its samples'
/// batch (actions zero).
pub fn model(
    dynamics: LinearDynamics,
    (m0, s0): (f64, f64),
    states: &[Vec<f64>],
) -> ConditionModel {
    let horizon = dynamics.horizon;
    let batch = TrajectoryBatch::new(
        states.len(),
        horizon,
        1,
        1,
        states.concat(),
        vec![0.0; states.len() * horizon],
    )
    .unwrap();
    ConditionModel {
        batch,
        dynamics,
        initial_mean: vec![m0],
        initial_covariance: vec![s0],
    }
}

/// A sample of `condition` with states [T, dX] and actions [T, dU].
pub fn sample(
    condition: usize,
    dx: usize,
    du: usize,
    states: Vec<f64>,
    actions: Vec<f64>,
) -> Sample {
    Sample::new(condition, 0, dx, du, states, actions).unwrap()
}

/// Trajectory settings with base KL step `base_kl_step` and multipliers in [0.01, 10].
pub fn trajectory_settings(base_kl_step: f64) -> TrajectorySettings {
    TrajectorySettings {
        base_kl_step,
        min_step_multiplier: 0.01,
        max_step_multiplier: 10.0,
        inner_iterations: 1,
        action_penalty: 0.0,
        pressure_penalty: 0.0,
        max_entropy_weight: 0.0,
    }
}

/// |a - b| ≤ tol · max(1, |b|), with both in the message.
#[track_caller]
pub fn assert_close(a: f64, b: f64, tol: f64, what: &str) {
    assert!(
        (a - b).abs() <= tol * b.abs().max(1.0),
        "{what}: {a} vs expected {b} (tolerance {tol})"
    );
}

/// [`assert_close`] element by element, and the same length.
#[track_caller]
pub fn assert_all_close(a: &[f64], b: &[f64], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: {a:?} vs {b:?}");
    for (x, y) in a.iter().zip(b) {
        assert_close(*x, *y, 1e-12, what);
    }
}
