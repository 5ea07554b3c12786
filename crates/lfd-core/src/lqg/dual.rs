//! Dual gradient descent on the KL multiplier η (`TrajOptLQRPython.update` of cbfinn/gps
//! with its defaults): find η such that the new controller's KL to the anchor is within 10%
//! of the budget ε = base_kl_step · step_mult · T.
//!
//! Starting from η_0 and the bracket [η_min, η_max] = [1e-8, 1e16], each iteration runs the
//! backward pass (which may raise η), the forward pass and the trajectory KL, and with
//! con = KL - ε stops if |con| < 0.1 ε; otherwise
//!
//! ```text
//! con < 0:  η_max = η,  η ← max(√(η_min η_max), 0.1 η_max)
//! con > 0:  η_min = η,  η ← min(√(η_min η_max), 10 η_min)
//! ```
//!
//! for at most 50 iterations. Without convergence the returned η is the next bracket value,
//! not the one that produced the returned controller (as in the reference).

use faer::traits::pulp::Arch;

use crate::controller::LinearGaussianController;
use crate::dynamics_model::LinearDynamics;
use crate::error::{LfdError, Result};
use crate::kernels::dispatch;

use super::augment::CostAugmentation;
use super::backward::{backward_with, check_backward_inputs, BackwardResult, BackwardWorkspace};
use super::forward::{
    check_controller_dynamics, check_initial_state, forward_into, ForwardWorkspace,
    StateActionMarginals,
};
use super::kl::{trajectory_kl_with, KlAnchor, KlWorkspace, TrajectoryKl};

/// Settings of the η search; [`Default`] gives the reference's defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DualSettings {
    /// Initial η.
    pub initial_kl_multiplier: f64,
    /// Base KL step per time step (`kl_step`, 0.2).
    pub base_kl_step: f64,
    /// Step-size multiplier (`step_mult`, 1.0).
    pub step_mult: f64,
    /// Lower end of the initial bracket (1e-8).
    pub min_kl_multiplier: f64,
    /// Upper end of the initial bracket (1e16).
    pub max_kl_multiplier: f64,
    /// Iteration bound (`DGD_MAX_ITER`, 50).
    pub max_iterations: usize,
}

impl Default for DualSettings {
    fn default() -> Self {
        DualSettings {
            initial_kl_multiplier: 1.0,
            base_kl_step: 0.2,
            step_mult: 1.0,
            min_kl_multiplier: 1e-8,
            max_kl_multiplier: 1e16,
            max_iterations: 50,
        }
    }
}

impl DualSettings {
    /// The KL budget ε = base_kl_step · step_mult · T of a horizon-T search.
    pub fn kl_budget(&self, horizon: usize) -> f64 {
        self.base_kl_step * self.step_mult * horizon as f64
    }

    fn validate(&self) -> Result<()> {
        let positive = |what: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(LfdError::InvalidParameter {
                    what: what.into(),
                    reason: format!("must be positive and finite, got {v}"),
                })
            }
        };
        positive("initial eta", self.initial_kl_multiplier)?;
        positive("base_kl_step", self.base_kl_step)?;
        positive("step_mult", self.step_mult)?;
        positive("min_eta", self.min_kl_multiplier)?;
        positive("max_eta", self.max_kl_multiplier)?;
        if self.min_kl_multiplier >= self.max_kl_multiplier || self.max_iterations == 0 {
            return Err(LfdError::InvalidParameter {
                what: "DGD bracket / iterations".into(),
                reason: format!(
                    "need min_eta < max_eta and at least one iteration, got [{}, {}], {}",
                    self.min_kl_multiplier, self.max_kl_multiplier, self.max_iterations
                ),
            });
        }
        Ok(())
    }
}

/// One iteration of the η search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DualIteration {
    /// η given to the backward pass.
    pub kl_multiplier_in: f64,
    /// η after the backward pass's retries.
    pub kl_multiplier_after_backward: f64,
    /// Number of backward sweeps.
    pub backward_attempts: usize,
    /// Total trajectory KL of the new controller.
    pub kl_divergence: f64,
    /// KL - ε.
    pub constraint: f64,
}

/// The outcome of the η search.
#[derive(Debug, Clone)]
pub struct DualResult {
    /// The last controller computed.
    pub controller: LinearGaussianController,
    /// The returned η (see the module doc).
    pub kl_multiplier: f64,
    /// ε = base_kl_step · step_mult · T.
    pub kl_step: f64,
    /// Total KL of `controller` to the anchor.
    pub kl_divergence: f64,
    /// Per-step KL (clamped at 0).
    pub kl_per_step: Vec<f64>,
    /// |KL - ε| < 0.1 ε at the last iteration.
    pub converged: bool,
    /// Number of iterations (backward-pass calls).
    pub iterations: usize,
    /// One entry per iteration.
    pub trace: Vec<DualIteration>,
    /// Forward-pass marginals of `controller`.
    pub marginals: StateActionMarginals,
}

/// The η search (module doc) for the augmented cost `augmentation`, the fitted `dynamics`,
/// the initial state N(x0_mean, x0_covariance) and the KL anchor `anchor` (the previous
/// controller). `condition` names the training condition in errors.
///
/// Each iteration is one `DualTrial` at η (backward, forward, KL), then the stopping
/// rule |con| < 0.1 ε, then the bracket step of `EtaBracket::next`.
pub fn dual_gradient_descent(
    dynamics: &LinearDynamics,
    x0_mean: &[f64],
    x0_covariance: &[f64],
    augmentation: &dyn CostAugmentation,
    anchor: &LinearGaussianController,
    settings: &DualSettings,
    condition: usize,
) -> Result<DualResult> {
    settings.validate()?;
    check_backward_inputs(dynamics, augmentation, settings.initial_kl_multiplier)?;
    check_controller_dynamics(anchor, dynamics)?;
    check_initial_state(x0_mean, x0_covariance, dynamics.state_dim)?;
    let kl_step = settings.kl_budget(dynamics.horizon);

    let mut trial = DualTrial::new(dynamics, x0_mean, x0_covariance, augmentation, anchor);
    let mut bracket = EtaBracket {
        min: settings.min_kl_multiplier,
        max: settings.max_kl_multiplier,
    };
    let mut eta = settings.initial_kl_multiplier;
    let mut trace = Vec::with_capacity(settings.max_iterations);
    let mut last = None;
    let mut converged = false;
    for _ in 0..settings.max_iterations {
        let (backward, kl_to_anchor) = trial.run(eta, condition)?;
        let kl = kl_to_anchor.total;
        let con = kl - kl_step;
        trace.push(DualIteration {
            kl_multiplier_in: eta,
            kl_multiplier_after_backward: backward.kl_multiplier,
            backward_attempts: backward.etas_tried.len(),
            kl_divergence: kl,
            constraint: con,
        });
        eta = backward.kl_multiplier;
        last = Some((backward.controller, kl_to_anchor));
        if con.abs() < 0.1 * kl_step {
            converged = true;
            break;
        }
        eta = bracket.next(eta, con);
    }
    let (controller, kl_to_anchor) = last.expect("at least one iteration runs");
    Ok(DualResult {
        controller,
        kl_multiplier: eta,
        kl_step,
        kl_divergence: kl_to_anchor.total,
        kl_per_step: kl_to_anchor.per_step,
        converged,
        iterations: trace.len(),
        trace,
        marginals: trial.marginals,
    })
}

/// The bracket [η_min, η_max] of the η search, narrowed by the sign of con = KL - ε.
struct EtaBracket {
    min: f64,
    max: f64,
}

impl EtaBracket {
    /// The next η after a trial at `eta` missed the budget by `con` (cbfinn/gps
    /// `TrajOptLQRPython.update`): a KL under budget (con < 0) means η was too large, so
    /// η_max = η and η ← max(√(η_min η_max), 0.1 η_max); over budget, η_min = η and
    /// η ← min(√(η_min η_max), 10 η_min). The geometric mean bisects in log η; the factor
    /// 10 caps each step at one decade.
    fn next(&mut self, eta: f64, con: f64) -> f64 {
        if con < 0.0 {
            self.max = eta;
            (self.min * self.max).sqrt().max(0.1 * self.max)
        } else {
            self.min = eta;
            (self.min * self.max).sqrt().min(10.0 * self.min)
        }
    }
}

/// One trial of the η search: the backward pass at η, the forward pass of its controller
/// and that controller's trajectory KL to the anchor, with the workspaces they reuse from
/// trial to trial. `marginals` holds the last trial's forward-pass marginals.
struct DualTrial<'a> {
    dynamics: &'a LinearDynamics,
    x0_mean: &'a [f64],
    x0_covariance: &'a [f64],
    augmentation: &'a dyn CostAugmentation,
    /// Computed once per η search: the anchor does not change between trials.
    kl_anchor: KlAnchor<'a>,
    backward_work: BackwardWorkspace,
    forward_work: ForwardWorkspace,
    kl_work: KlWorkspace,
    marginals: StateActionMarginals,
    arch: Arch,
}

impl<'a> DualTrial<'a> {
    fn new(
        dynamics: &'a LinearDynamics,
        x0_mean: &'a [f64],
        x0_covariance: &'a [f64],
        augmentation: &'a dyn CostAugmentation,
        anchor: &'a LinearGaussianController,
    ) -> Self {
        let (horizon, dx, du) = (dynamics.horizon, dynamics.state_dim, dynamics.action_dim);
        let d = dx + du;
        DualTrial {
            dynamics,
            x0_mean,
            x0_covariance,
            augmentation,
            kl_anchor: KlAnchor::new(anchor),
            backward_work: BackwardWorkspace::new(horizon, dx, du, false),
            forward_work: ForwardWorkspace::new(dx, du),
            kl_work: KlWorkspace::new(dx, du),
            marginals: StateActionMarginals {
                horizon,
                state_dim: dx,
                action_dim: du,
                mean: vec![0.0; horizon * d],
                covariance: vec![0.0; horizon * d * d],
            },
            arch: Arch::new(),
        }
    }

    /// The three passes at η. Each runs inside a SIMD dispatch, so that its loops (inlined
    /// into the dispatched closure) are compiled for the widest vector instructions the CPU
    /// has (AVX2 where present). LLVM neither fuses nor reorders the floating-point
    /// operations, so the results equal the scalar build's.
    fn run(&mut self, eta: f64, condition: usize) -> Result<(BackwardResult, TrajectoryKl)> {
        let (dynamics, augmentation) = (self.dynamics, self.augmentation);
        let backward_work = &mut self.backward_work;
        let backward = dispatch(
            self.arch,
            #[inline(always)]
            || backward_with(dynamics, augmentation, eta, condition, backward_work),
        )?;
        let (forward_work, marginals) = (&mut self.forward_work, &mut self.marginals);
        dispatch(
            self.arch,
            #[inline(always)]
            || {
                forward_into(
                    &backward.controller,
                    dynamics,
                    self.x0_mean,
                    self.x0_covariance,
                    forward_work,
                    marginals,
                )
            },
        );
        let (kl_anchor, kl_work) = (&self.kl_anchor, &mut self.kl_work);
        let kl_to_anchor = dispatch(
            self.arch,
            #[inline(always)]
            || trajectory_kl_with(&self.marginals, &backward.controller, kl_anchor, kl_work),
        )?;
        Ok((backward, kl_to_anchor))
    }
}
