//! The GPS loop end to end on a small real problem: a damped point mass in 3-D whose position
//! is its own object marker, two starting placements (the state's mount block, as the hand's
//! placement is in hand-sim), and one demonstration from each, moving by the same offset. The
//! global policy is linear, μ(x) = W x + b, fitted by precision-weighted least squares: a
//! feedback law towards start + offset can serve both placements.
//! Checks that the LfD cost falls, that each controller selects the demonstration of its own
//! placement, that the policy ends where its controllers do, and that a run is a function of
//! its seed whatever the thread count, under BADMM and under MDGPS (sampling the controllers
//! or the policy).

use gps::{
    Algorithm, BadmmSettings, ConditionState, DemoSelection, FitSettings, GlobalPolicy,
    GpsSettings, IterationOutcome, MdgpsSettings, MeanPolicy, PolicyFitSettings, PolicyLearner,
    Problem, RegressionBatch, SampleSettings, StepRule, TrajectorySettings,
};
use lfd_core::demo_targets::DemoTargets;
use lfd_core::dynamics_fit::GmmPriorConfig;
use lfd_core::linalg::{cholesky_upper, inverse_from_upper_cholesky};
use lfd_core::{
    BlockKind, ConditionInfo, Environment, LfdError, LinearGaussianController, NoiseFreeController,
    Policy, Sample, Split, StateBlock, StateLayout,
};

const HORIZON: usize = 20;
const DT: f64 = 0.1;
const DX: usize = 9;
const DU: usize = 3;
const STARTS: [[f64; 3]; 2] = [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0]];
const GOALS: [[f64; 3]; 2] = [[0.1, 0.05, 0.0], [0.3, 0.05, 0.0]];

/// Standard normal numbers from a seed: SplitMix64 and Box-Muller.
struct Normals(u64);

impl Normals {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn next(&mut self) -> f64 {
        let (a, b) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

/// v' = 0.9 v + dt (u + w), p' = p + dt v', w ~ N(0, 0.01² I); the state is (p, v, start).
struct PointMass {
    layout: StateLayout,
    conditions: Vec<ConditionInfo>,
}

#[derive(Debug, thiserror::Error)]
#[error("point mass: {0}")]
struct PointMassError(#[from] LfdError);

impl PointMass {
    fn new() -> PointMass {
        let blocks = vec![
            StateBlock {
                kind: BlockKind::MarkerPositions,
                size: 3,
            },
            StateBlock {
                kind: BlockKind::MarkerVelocities,
                size: 3,
            },
            StateBlock {
                kind: BlockKind::Mount,
                size: 3,
            },
        ];
        let conditions = ["left", "right"]
            .map(|name| ConditionInfo {
                name: name.into(),
                split: Split::Train,
            })
            .to_vec();
        PointMass {
            layout: StateLayout::new(blocks, vec!["mass".into()], DU).unwrap(),
            conditions,
        }
    }
}

impl Environment for PointMass {
    type Error = PointMassError;
    /// The final position.
    type Report = [f64; 3];

    fn layout(&self) -> &StateLayout {
        &self.layout
    }
    fn horizon(&self) -> usize {
        HORIZON
    }
    fn control_rate_hz(&self) -> f64 {
        1.0 / DT
    }
    fn conditions(&self) -> &[ConditionInfo] {
        &self.conditions
    }
    fn rollout(
        &self,
        condition: usize,
        policy: &dyn Policy,
        seed: u64,
    ) -> Result<Sample, Self::Error> {
        self.rollout_reported(condition, policy, seed, false)
            .map(|(s, _)| s)
    }
    fn rollout_reported(
        &self,
        condition: usize,
        policy: &dyn Policy,
        seed: u64,
        _record: bool,
    ) -> Result<(Sample, [f64; 3]), Self::Error> {
        let mut normals = Normals(seed);
        let mut x = [0.0; DX];
        x[..3].copy_from_slice(&STARTS[condition]);
        x[6..].copy_from_slice(&STARTS[condition]);
        let (mut states, mut actions) = (Vec::new(), Vec::new());
        let (mut noise, mut u) = ([0.0; DU], [0.0; DU]);
        for t in 0..HORIZON {
            noise.iter_mut().for_each(|z| *z = normals.next());
            policy.act(t, &x, &noise, &mut u);
            states.extend_from_slice(&x);
            actions.extend_from_slice(&u);
            for a in 0..3 {
                x[3 + a] = 0.9 * x[3 + a] + DT * (u[a] + 0.01 * normals.next());
                x[a] += DT * x[3 + a];
            }
        }
        let sample = Sample::new(condition, seed, DX, DU, states, actions)?;
        Ok((sample, [x[0], x[1], x[2]]))
    }
}

/// Demonstration d moves the mass from its placement's start to its goal at constant speed.
fn demo_targets() -> DemoTargets {
    let mut means = Vec::new();
    for t in 0..HORIZON {
        for d in 0..2 {
            let step: Vec<f64> = (0..3)
                .map(|a| (GOALS[d][a] - STARTS[d][a]) / (HORIZON - 1) as f64)
                .collect();
            means.extend((0..3).map(|a| STARTS[d][a] + step[a] * t as f64));
            means.extend(step.iter().map(|s| s / DT));
        }
    }
    const K: usize = 6;
    let mut cov = vec![0.0; 2 * K * K];
    for d in 0..2 {
        for i in 0..K {
            cov[d * K * K + i * K + i] = if i < 3 { 1e-4 } else { 1e-2 };
        }
    }
    DemoTargets::new(HORIZON, 2, K, means, cov).unwrap()
}

/// μ(x) = W x + b with Σ_π diagonal, fitted by minimising Σ_n w_n (μ(x_n) - u_n)ᵀ P_n
/// (μ(x_n) - u_n) + 1e-8 |θ|² in closed form.
#[derive(Clone)]
struct LinearPolicy {
    /// [W b], row-major dU x (dX + 1).
    theta: Vec<f64>,
    variance: Vec<f64>,
    normalised: bool,
}

impl GlobalPolicy for LinearPolicy {
    fn action_dim(&self) -> usize {
        DU
    }
    fn mean_action(&self, state: &[f64], action: &mut [f64]) {
        for (a, out) in action.iter_mut().enumerate() {
            let row = &self.theta[a * (DX + 1)..(a + 1) * (DX + 1)];
            *out = row[DX] + row[..DX].iter().zip(state).map(|(w, x)| w * x).sum::<f64>();
        }
    }
    fn action_variance(&self) -> &[f64] {
        &self.variance
    }
}

impl PolicyLearner for LinearPolicy {
    type Error = LfdError;
    type Policy = LinearPolicy;

    fn policy(&self) -> &LinearPolicy {
        self
    }
    fn is_normalised(&self) -> bool {
        self.normalised
    }
    fn fit_normalisation(&mut self, _batch: &RegressionBatch) {
        self.normalised = true;
    }
    fn fit(&mut self, batch: &RegressionBatch, _settings: &FitSettings) -> Result<f64, LfdError> {
        let m = DU * (DX + 1);
        let (mut normal, mut rhs) = (vec![0.0; m * m], vec![0.0; m]);
        for n in 0..batch.len() {
            let w = batch.weights[n];
            let p = &batch.precisions[n * DU * DU..(n + 1) * DU * DU];
            let u = &batch.targets[n * DU..(n + 1) * DU];
            let z: Vec<f64> = batch.states[n * DX..(n + 1) * DX]
                .iter()
                .copied()
                .chain([1.0])
                .collect();
            for a in 0..DU {
                let pu: f64 = (0..DU).map(|b| p[a * DU + b] * u[b]).sum();
                for j in 0..=DX {
                    rhs[a * (DX + 1) + j] += w * z[j] * pu;
                    for b in 0..DU {
                        for l in 0..=DX {
                            normal[(a * (DX + 1) + j) * m + b * (DX + 1) + l] +=
                                w * p[a * DU + b] * z[j] * z[l];
                        }
                    }
                }
            }
        }
        (0..m).for_each(|i| normal[i * m + i] += 1e-8);
        let (mut r, mut work, mut inverse) = (vec![0.0; m * m], vec![0.0; m * m], vec![0.0; m * m]);
        cholesky_upper(&normal, m, &mut r)?;
        inverse_from_upper_cholesky(&r, m, &mut work, &mut inverse);
        self.theta = (0..m)
            .map(|i| (0..m).map(|j| inverse[i * m + j] * rhs[j]).sum())
            .collect();
        let total: f64 = batch.weights.iter().sum();
        let mut mean_precision = [0.0; DU];
        let mut loss = 0.0;
        let mut mu = [0.0; DU];
        for n in 0..batch.len() {
            let (w, p) = (
                batch.weights[n],
                &batch.precisions[n * DU * DU..(n + 1) * DU * DU],
            );
            self.mean_action(&batch.states[n * DX..(n + 1) * DX], &mut mu);
            let e: Vec<f64> = (0..DU).map(|a| mu[a] - batch.targets[n * DU + a]).collect();
            for a in 0..DU {
                mean_precision[a] += w * p[a * DU + a] / total;
                loss += w * e[a] * (0..DU).map(|b| p[a * DU + b] * e[b]).sum::<f64>() / total;
            }
        }
        self.variance = mean_precision.iter().map(|p| 1.0 / p).collect();
        Ok(loss)
    }
}

fn settings(seed: u64, algorithm: Algorithm) -> GpsSettings {
    GpsSettings {
        seed,
        algorithm,
        selection: DemoSelection::MixtureKl,
        samples: SampleSettings {
            per_condition: 5,
            policy_rollouts: 2,
            noise_smoothing: None,
        },
        trajectory: TrajectorySettings {
            base_kl_step: 1.0,
            min_step_multiplier: 0.01,
            // MDGPS's steps are bounded by its KL to the policy rather than by the duals, and
            // at 10 its multiplier swings the KL between 2 and 200 nats here; 3 is what the
            // reference's MDGPS example (mjc_mdgps_example) uses.
            max_step_multiplier: match algorithm {
                Algorithm::Badmm => 10.0,
                Algorithm::Mdgps(_) => 3.0,
            },
            inner_iterations: 2,
            action_penalty: 1e-3,
            pressure_penalty: 0.0,
            max_entropy_weight: 0.0,
        },
        dynamics_regularization: 1e-6,
        badmm: BadmmSettings {
            lagrange_step: 0.1,
            policy_weight_step: 5.0,
        },
        policy: PolicyFitSettings {
            epochs: 1,
            batch_size: 1,
            learning_rate: 0.0,
            weight_decay: 0.0,
            early_stopping: None,
        },
    }
}

/// Trains `iterations` outer iterations and returns every iteration's outcome, the final
/// conditions and the learner.
fn train(
    seed: u64,
    iterations: usize,
    algorithm: Algorithm,
) -> (
    Vec<IterationOutcome<[f64; 3]>>,
    Vec<ConditionState>,
    LinearPolicy,
) {
    let environment = PointMass::new();
    let targets = demo_targets();
    let settings = settings(seed, algorithm);
    let problem = Problem {
        environment: &environment,
        targets: &targets,
        settings: &settings,
    };
    let prior = GmmPriorConfig {
        max_clusters: 4,
        ..GmmPriorConfig::default()
    };
    let mut conditions: Vec<ConditionState> = (0..2)
        .map(|c| {
            let controller =
                LinearGaussianController::open_loop(HORIZON, DX, &[0.0; DU], 0.1).unwrap();
            ConditionState::new(
                c,
                environment.conditions()[c].name.clone(),
                controller,
                0.01,
                &prior,
            )
            .unwrap()
        })
        .collect();
    let mut learner = LinearPolicy {
        theta: vec![0.0; DU * (DX + 1)],
        variance: vec![1.0; DU],
        normalised: false,
    };
    let outcomes = (0..iterations)
        .map(|k| gps::run_iteration(&problem, &mut conditions, &mut learner, k, |_| {}).unwrap())
        .collect();
    (outcomes, conditions, learner)
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

const MDGPS: Algorithm = Algorithm::Mdgps(MdgpsSettings {
    sample_on_policy: false,
    step_rule: StepRule::Laplace,
});
const MDGPS_ON_POLICY: Algorithm = Algorithm::Mdgps(MdgpsSettings {
    sample_on_policy: true,
    step_rule: StepRule::Laplace,
});

/// Trains `algorithm` for `iterations` iterations and checks that the cost falls, that each
/// controller follows its own placement's demonstration and that the policy ends where its
/// controllers do.
fn check_cost_selection_and_policy(algorithm: Algorithm, iterations: usize) {
    let (outcomes, conditions, learner) = train(3, iterations, algorithm);
    let (first, last) = (&outcomes[0], &outcomes[outcomes.len() - 1]);
    for c in 0..2 {
        let (before, after) = (first.conditions[c].mean_cost, last.conditions[c].mean_cost);
        assert!(
            after < 0.2 * before,
            "{algorithm:?}, condition {c}: LfD cost {before} -> {after}"
        );
        let weights = &last.conditions[c].correspondence;
        let own: f64 = (0..HORIZON).map(|t| weights[t * 2 + c]).sum::<f64>() / HORIZON as f64;
        assert!(
            own > 0.9,
            "{algorithm:?}: condition {c} follows its own demonstration with mean weight {own}"
        );
    }
    let environment = PointMass::new();
    for (c, cond) in conditions.iter().enumerate() {
        let (_, controller_end) = environment
            .rollout_reported(c, &NoiseFreeController(&cond.controller), 11, false)
            .unwrap();
        let (_, policy_end) = environment
            .rollout_reported(c, &MeanPolicy(&learner), 11, false)
            .unwrap();
        assert!(
            distance(controller_end, GOALS[c]) < 0.03,
            "{algorithm:?}: controller {c} ends at {controller_end:?}"
        );
        assert!(
            distance(policy_end, controller_end) < 0.03,
            "{algorithm:?}: policy at {c} ends at {policy_end:?}, its controller at {controller_end:?}"
        );
    }
}

#[test]
fn cost_falls_each_controller_selects_its_demonstration_and_the_policy_follows() {
    check_cost_selection_and_policy(Algorithm::Badmm, 8);
}

/// 12 iterations rather than 8: MDGPS takes one C-step per iteration (BADMM two inner ones
/// here), and its step multiplier swings before it settles; by 12 its policies end within 2
/// cm of the goals (BADMM's within 2.1 cm at 8).
#[test]
fn under_mdgps_too() {
    check_cost_selection_and_policy(MDGPS, 12);
}

#[test]
fn under_mdgps_sampling_the_policy_too() {
    check_cost_selection_and_policy(MDGPS_ON_POLICY, 12);
}

/// MDGPS's C-step stays within its KL bound to the policy linearisation, and its step-size
/// rule moves the multipliers of both conditions by the same ratio (so their KL budgets,
/// equal at the start, stay equal).
#[test]
fn mdgps_moves_every_step_multiplier_by_one_ratio() {
    let (outcomes, _, _) = train(3, 5, MDGPS);
    let budgets: Vec<[f64; 2]> = outcomes
        .iter()
        .map(|o| [o.conditions[0].kl_budget, o.conditions[1].kl_budget])
        .collect();
    for (o, b) in outcomes.iter().zip(&budgets) {
        assert_eq!(b[0], b[1], "budgets {budgets:?}");
        for c in &o.conditions {
            assert!(c.rejection.is_some() || c.update_kl <= 1.1 * c.kl_budget);
            assert!(c.policy_kl.is_finite() && c.policy_kl >= 0.0);
        }
    }
    assert!(
        budgets.windows(2).any(|w| w[0] != w[1]),
        "the step multiplier never moved: {budgets:?}"
    );
}

/// Trains 3 iterations at `seed` on one thread and on the default pool; the two must agree
/// bit for bit, and another seed must differ.
fn check_seed_and_thread_count(algorithm: Algorithm) {
    let serial = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let (a, conditions_a, learner_a) = serial.install(|| train(5, 3, algorithm));
    let (b, conditions_b, learner_b) = train(5, 3, algorithm);
    assert_eq!(conditions_a, conditions_b);
    assert_eq!(learner_a.theta, learner_b.theta);
    let costs = |o: &[IterationOutcome<[f64; 3]>]| -> Vec<f64> {
        o.iter()
            .flat_map(|i| i.conditions.iter().map(|c| c.mean_cost))
            .collect()
    };
    assert_eq!(costs(&a), costs(&b));
    let (c, _, _) = train(6, 3, algorithm);
    assert_ne!(costs(&a), costs(&c));
}

#[test]
fn a_run_is_a_function_of_its_seed_whatever_the_thread_count() {
    check_seed_and_thread_count(Algorithm::Badmm);
}

#[test]
fn an_mdgps_run_is_a_function_of_its_seed_whatever_the_thread_count() {
    check_seed_and_thread_count(MDGPS_ON_POLICY);
}
