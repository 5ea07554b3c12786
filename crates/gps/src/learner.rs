//! What guided policy search needs of the global policy: a supervised fit to the local
//! controllers' actions (BADMM's policy step), its mean action and its action covariance.
//!
//! The learner is the only part of the method that depends on the function class (the
//! paper's neural network, gps-cli's libtorch MLP, or the linear policy of this crate's
//! tests); everything else sees it through [`PolicyLearner`].

/// The data of one supervised policy update (BADMM's policy step), N rows:
/// minimise Σ_n w_n (μ_θ(x_n) - u_n)ᵀ P_n (μ_θ(x_n) - u_n) / Σ_n w_n.
#[derive(Debug, Clone, PartialEq)]
pub struct RegressionBatch {
    /// x_n, [N, dX].
    pub states: Vec<f64>,
    /// u_n, the targets, [N, dU].
    pub targets: Vec<f64>,
    /// P_n, the precisions, [N, dU, dU].
    pub precisions: Vec<f64>,
    /// w_n ≥ 0.
    pub weights: Vec<f64>,
}

impl RegressionBatch {
    /// An empty batch.
    pub fn new() -> RegressionBatch {
        RegressionBatch {
            states: Vec::new(),
            targets: Vec::new(),
            precisions: Vec::new(),
            weights: Vec::new(),
        }
    }

    /// N, the number of rows.
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    /// Whether the batch has no rows.
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }
}

impl Default for RegressionBatch {
    fn default() -> Self {
        RegressionBatch::new()
    }
}

/// The optimiser settings of one policy update; a learner without an iterative optimiser
/// (a least-squares fit) may ignore them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitSettings {
    pub epochs: usize,
    pub batch_size: usize,
    pub learning_rate: f64,
    pub weight_decay: f64,
    /// Seeds the minibatch order.
    pub shuffle_seed: u64,
    /// Stop before `epochs` once a held-out share of the batch stops improving; None runs
    /// every epoch.
    pub early_stopping: Option<EarlyStopping>,
}

/// Early stopping of a policy update on a held-out share of its batch: fewer optimiser
/// steps once the warm-started network fits, since each step's cost is libtorch's per-call
/// overhead, not arithmetic (docs/experiments.md, "Valve training, e6e7410 against the
/// merged main").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EarlyStopping {
    /// The share of the rows held out, in (0, 1).
    pub validation_fraction: f64,
    /// Epochs without a better held-out loss before the update stops.
    pub patience: usize,
}

/// A global policy π_θ(u | x) = N(μ_θ(x), Σ_π) with diagonal Σ_π.
pub trait GlobalPolicy {
    /// dU.
    fn action_dim(&self) -> usize;
    /// Writes μ_θ(x) into `action`.
    fn mean_action(&self, state: &[f64], action: &mut [f64]);
    /// diag(Σ_π).
    fn action_variance(&self) -> &[f64];
}

/// What trains the global policy by regression. The trained policy is plain data
/// ([`PolicyLearner::policy`]) that rollouts share between threads; the learner itself (a
/// libtorch network, say) need not be shareable.
pub trait PolicyLearner {
    type Error: std::error::Error + Send + Sync + 'static;
    type Policy: GlobalPolicy + Sync;

    /// The current policy.
    fn policy(&self) -> &Self::Policy;
    /// Whether the input and output normalisation has been fixed (at the first update).
    fn is_normalised(&self) -> bool;
    /// Fixes the normalisation from the first update's data, as the public GPS code does
    /// (`policy_opt` computes its scale and bias once, at the first update).
    fn fit_normalisation(&mut self, batch: &RegressionBatch);
    /// One policy update on `batch`; returns the final training loss. Afterwards Σ_π must be
    /// 1 / diag(Σ_n w_n P_n / Σ_n w_n), the public GPS code's choice.
    fn fit(&mut self, batch: &RegressionBatch, settings: &FitSettings) -> Result<f64, Self::Error>;
}

/// A policy's noise-free actions u = μ_θ(x), as an [`lfd_core::Policy`] for rollouts.
pub struct MeanPolicy<'a, P: ?Sized>(pub &'a P);

impl<P: GlobalPolicy + Sync + ?Sized> lfd_core::Policy for MeanPolicy<'_, P> {
    fn act(&self, _t: usize, state: &[f64], _noise: &[f64], action: &mut [f64]) {
        self.0.mean_action(state, action);
    }
}

/// A policy's stochastic actions u = μ_θ(x) + √diag(Σ_π) ⊙ z (the reference's
/// `TfPolicy.act`: the mean plus the Cholesky factor of Σ_π times the noise), as an
/// [`lfd_core::Policy`] for MDGPS's on-policy samples. z is the environment's per-step
/// noise, or the episode's precomputed (smoothed) noise `[T, dU]` when one is given.
pub struct NoisyPolicy<'a, P: ?Sized> {
    policy: &'a P,
    std: Vec<f64>,
    noise: Option<Vec<f64>>,
}

impl<'a, P: GlobalPolicy + ?Sized> NoisyPolicy<'a, P> {
    /// `policy` exploring with its own variance, from the environment's noise or, given
    /// `noise` ([T, dU]), from that.
    pub fn new(policy: &'a P, noise: Option<Vec<f64>>) -> NoisyPolicy<'a, P> {
        let std = policy.action_variance().iter().map(|v| v.sqrt()).collect();
        NoisyPolicy { policy, std, noise }
    }
}

impl<P: GlobalPolicy + Sync + ?Sized> lfd_core::Policy for NoisyPolicy<'_, P> {
    fn act(&self, t: usize, state: &[f64], noise: &[f64], action: &mut [f64]) {
        self.policy.mean_action(state, action);
        let du = action.len();
        let z = match &self.noise {
            Some(episode) => &episode[t * du..(t + 1) * du],
            None => noise,
        };
        for ((u, s), z) in action.iter_mut().zip(&self.std).zip(z) {
            *u += s * z;
        }
    }
}
