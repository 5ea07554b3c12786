//! The neural-network policy π_θ(u|x) = N(μ_θ(x), diag σ²): an MLP on tch (libtorch) trained
//! by BADMM's precision-weighted regression, and its [`PolicySnapshot`], the saved form.
//!
//! The network sees the normalised state z = (x - x_mean) / x_std and outputs the normalised
//! action; μ_θ(x) = u_offset + u_scale ⊙ MLP(z). Both normalisations are fitted once, on the
//! first policy update's data, and are part of the saved policy. Rollouts and evaluation run the
//! snapshot's plain-Rust forward pass (no libtorch, thread-safe, deterministic); training runs
//! on libtorch on the CPU, or on CUDA when asked for and available.

use serde::{Deserialize, Serialize};
use tch::nn::{self, Module, OptimizerConfig};
use tch::{Device, Kind, Tensor};

use gps::{EarlyStopping, FitSettings, GlobalPolicy, PolicyLearner, RegressionBatch};

use crate::native_mlp::{NativeMlp, RegressionRows};

/// Why the policy network could not be built, restored or trained.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The network or its data are not what was expected.
    #[error("{0}")]
    Invalid(String),
    /// libtorch failed.
    #[error("{context}: {source}")]
    Torch {
        context: &'static str,
        #[source]
        source: tch::TchError,
    },
}

/// The saved policy format version.
pub const POLICY_FORMAT_VERSION: u32 = 1;

/// One dense layer, y = W x + b, W stored row-major [outputs, inputs] in f32 as trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DenseLayer {
    pub inputs: usize,
    pub outputs: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

/// Where the marker positions and the hand mount sit in the state, for the hand-relative
/// observation: the network sees each marker's position minus the mount position (the object
/// as the hand sees it) and not the mount's own position, which makes the policy invariant to
/// moving hand and object together.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HandRelative {
    /// Index of the first marker coordinate (x of marker 0) in the state.
    pub marker_positions_start: usize,
    pub markers: usize,
    /// Index of the mount's x; y and z follow.
    pub mount_start: usize,
}

/// A trained policy as plain data (the `policy.json` of a run): ReLU MLP weights, state and
/// action normalisation, and the diagonal action variance σ².
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicySnapshot {
    pub format_version: u32,
    pub state_dim: usize,
    pub action_dim: usize,
    pub state_mean: Vec<f64>,
    pub state_std: Vec<f64>,
    pub action_offset: Vec<f64>,
    pub action_scale: Vec<f64>,
    /// Hidden layers (ReLU after each) then the linear output layer.
    pub layers: Vec<DenseLayer>,
    /// σ², the policy's diagonal action variance.
    pub action_variance: Vec<f64>,
    /// If set, the network's input is the hand-relative observation of the state.
    pub hand_relative: Option<HandRelative>,
}

impl PolicySnapshot {
    /// The network's input before normalisation: the state, or, when `hand_relative` is set,
    /// the state with marker positions p_m - p_mount and the mount block zeroed (a constant
    /// input, so the network cannot tell where in the task frame hand and object stand).
    pub fn observe(&self, state: &[f64]) -> Vec<f64> {
        let mut obs = state.to_vec();
        if let Some(h) = self.hand_relative {
            for m in 0..h.markers {
                for axis in 0..3 {
                    obs[h.marker_positions_start + 3 * m + axis] -= state[h.mount_start + axis];
                }
            }
            obs[h.mount_start..h.mount_start + 3].fill(0.0);
        }
        obs
    }

    /// μ_θ(x), computed in f64 from the f32 weights.
    pub fn mean_action(&self, state: &[f64], action: &mut [f64]) {
        let mut h: Vec<f64> = self
            .observe(state)
            .iter()
            .zip(self.state_mean.iter().zip(&self.state_std))
            .map(|(x, (m, s))| (x - m) / s)
            .collect();
        for (li, layer) in self.layers.iter().enumerate() {
            let mut out = vec![0.0; layer.outputs];
            for (o, v) in out.iter_mut().enumerate() {
                let row = &layer.weight[o * layer.inputs..(o + 1) * layer.inputs];
                let mut s = layer.bias[o] as f64;
                for (w, x) in row.iter().zip(&h) {
                    s += *w as f64 * x;
                }
                *v = if li + 1 < self.layers.len() {
                    s.max(0.0)
                } else {
                    s
                };
            }
            h = out;
        }
        for (i, a) in action.iter_mut().enumerate() {
            *a = self.action_offset[i] + self.action_scale[i] * h[i];
        }
    }

    /// Checks the version and every shape; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.format_version != POLICY_FORMAT_VERSION {
            return Err(format!(
                "field `format_version`: expected {POLICY_FORMAT_VERSION}, got {}",
                self.format_version
            ));
        }
        let (dx, du) = (self.state_dim, self.action_dim);
        for (name, v, n) in [
            ("state_mean", &self.state_mean, dx),
            ("state_std", &self.state_std, dx),
            ("action_offset", &self.action_offset, du),
            ("action_scale", &self.action_scale, du),
            ("action_variance", &self.action_variance, du),
        ] {
            if v.len() != n || v.iter().any(|x| !x.is_finite()) {
                return Err(format!("field `{name}`: expected {n} finite numbers"));
            }
        }
        let mut inputs = dx;
        for (i, l) in self.layers.iter().enumerate() {
            if l.inputs != inputs
                || l.weight.len() != l.inputs * l.outputs
                || l.bias.len() != l.outputs
            {
                return Err(format!("field `layers[{i}]`: inconsistent shape"));
            }
            inputs = l.outputs;
        }
        if self.layers.is_empty() || inputs != du {
            return Err("field `layers`: the last layer must output the action".into());
        }
        if let Some(h) = self.hand_relative {
            if h.marker_positions_start + 3 * h.markers > dx || h.mount_start + 3 > dx {
                return Err("field `hand_relative`: indices outside the state".into());
            }
        }
        Ok(())
    }
}

impl lfd_core::Policy for PolicySnapshot {
    /// u = μ_θ(x) + σ ⊙ z.
    fn act(&self, _t: usize, state: &[f64], noise: &[f64], action: &mut [f64]) {
        self.mean_action(state, action);
        for ((a, z), v) in action.iter_mut().zip(noise).zip(&self.action_variance) {
            *a += v.sqrt() * z;
        }
    }
}

/// The snapshot without exploration noise: u = μ_θ(x) (used for evaluation).
pub struct MeanPolicy<'a>(pub &'a PolicySnapshot);

impl lfd_core::Policy for MeanPolicy<'_> {
    fn act(&self, _t: usize, state: &[f64], _noise: &[f64], action: &mut [f64]) {
        self.0.mean_action(state, action);
    }
}

/// The trainable network: a libtorch MLP plus the normalisation it was built with.
pub struct PolicyNetwork {
    vars: nn::VarStore,
    mlp: nn::Sequential,
    hidden: Vec<usize>,
    snapshot: PolicySnapshot,
    /// Whether the normalisation has been fitted (at the first update).
    normalised: bool,
    /// What runs the updates' optimiser steps.
    trainer: Trainer,
}

/// What runs a policy update's forward passes, gradients and Adam steps. Both compute the same
/// loss, gradient and Adam update; their sums are ordered differently, so they agree to
/// rounding, not to the bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Trainer {
    /// libtorch's autograd and Adam, on the CPU or on CUDA (`policy.device`).
    #[default]
    Libtorch,
    /// [`crate::native_mlp`]: the same arithmetic in plain Rust on the CPU, without
    /// libtorch's per-call dispatch.
    Native,
}

fn device_from_name(name: &str) -> Result<Device, PolicyError> {
    match name {
        "cpu" => Ok(Device::Cpu),
        "cuda" if tch::Cuda::is_available() => Ok(Device::Cuda(0)),
        "cuda" => Err(PolicyError::Invalid(
            "policy.device = \"cuda\" but no CUDA device is available to libtorch".into(),
        )),
        other => Err(PolicyError::Invalid(format!("unknown device `{other}`"))),
    }
}

fn build_mlp(root: &nn::Path, dx: usize, du: usize, hidden: &[usize]) -> nn::Sequential {
    let mut seq = nn::seq();
    let mut inputs = dx as i64;
    for (i, &h) in hidden.iter().enumerate() {
        seq = seq
            .add(nn::linear(
                root / format!("hidden{i}"),
                inputs,
                h as i64,
                Default::default(),
            ))
            .add_fn(|x| x.relu());
        inputs = h as i64;
    }
    seq.add(nn::linear(
        root / "output",
        inputs,
        du as i64,
        Default::default(),
    ))
}

/// Layers with weights and biases uniform in ±1/√fan_in, from a generator seeded with `seed`.
fn initial_layers(dx: usize, du: usize, hidden: &[usize], seed: u64) -> Vec<DenseLayer> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut inputs = dx;
    hidden
        .iter()
        .copied()
        .chain(std::iter::once(du))
        .map(|outputs| {
            let bound = 1.0 / (inputs as f32).sqrt();
            let mut draw = |n: usize| -> Vec<f32> {
                (0..n).map(|_| rng.random_range(-bound..bound)).collect()
            };
            let layer = DenseLayer {
                inputs,
                outputs,
                weight: draw(inputs * outputs),
                bias: draw(outputs),
            };
            inputs = outputs;
            layer
        })
        .collect()
}

impl PolicyNetwork {
    /// A freshly initialised network, with identity normalisation and unit action variance
    /// until the first update. Weights and biases are drawn uniformly from ±1/√fan_in (the
    /// bound of libtorch's default linear initialisation) by our own generator seeded with
    /// `seed`, so initialisation does not depend on libtorch's global random state.
    pub fn new(
        state_dim: usize,
        action_dim: usize,
        hidden: &[usize],
        seed: u64,
        device: &str,
        hand_relative: Option<HandRelative>,
    ) -> Result<PolicyNetwork, PolicyError> {
        let device = device_from_name(device)?;
        let vars = nn::VarStore::new(device);
        let mlp = build_mlp(&vars.root(), state_dim, action_dim, hidden);
        let mut net = PolicyNetwork {
            vars,
            mlp,
            hidden: hidden.to_vec(),
            normalised: false,
            trainer: Trainer::Libtorch,
            snapshot: PolicySnapshot {
                format_version: POLICY_FORMAT_VERSION,
                state_dim,
                action_dim,
                state_mean: vec![0.0; state_dim],
                state_std: vec![1.0; state_dim],
                action_offset: vec![0.0; action_dim],
                action_scale: vec![1.0; action_dim],
                layers: Vec::new(),
                action_variance: vec![1.0; action_dim],
                hand_relative,
            },
        };
        let layers = initial_layers(state_dim, action_dim, hidden, seed);
        net.write_layers(&layers)?;
        net.snapshot.layers = layers;
        Ok(net)
    }

    /// A network holding exactly the weights of `snapshot` (for resuming training), whose
    /// normalisation was fitted if `normalised`.
    pub fn from_snapshot(
        snapshot: &PolicySnapshot,
        device: &str,
        normalised: bool,
    ) -> Result<Self, PolicyError> {
        snapshot.validate().map_err(PolicyError::Invalid)?;
        let hidden: Vec<usize> = snapshot.layers[..snapshot.layers.len() - 1]
            .iter()
            .map(|l| l.outputs)
            .collect();
        let mut net = PolicyNetwork::new(
            snapshot.state_dim,
            snapshot.action_dim,
            &hidden,
            0,
            device,
            snapshot.hand_relative,
        )?;
        net.write_layers(&snapshot.layers)?;
        net.snapshot = snapshot.clone();
        net.normalised = normalised;
        Ok(net)
    }

    /// The network with its updates run by `trainer` (libtorch unless set).
    pub fn with_trainer(mut self, trainer: Trainer) -> PolicyNetwork {
        self.trainer = trainer;
        self
    }

    /// The current policy as plain data.
    pub fn snapshot(&self) -> &PolicySnapshot {
        &self.snapshot
    }

    fn layer_names(&self) -> Vec<String> {
        (0..self.hidden.len())
            .map(|i| format!("hidden{i}"))
            .chain(std::iter::once("output".to_string()))
            .collect()
    }

    fn read_layers(&self) -> Result<Vec<DenseLayer>, PolicyError> {
        let vars = self.vars.variables();
        self.layer_names()
            .iter()
            .map(|name| {
                let w = &vars[&format!("{name}.weight")];
                let b = &vars[&format!("{name}.bias")];
                let size = w.size();
                let to_vec = |t: &Tensor| -> Result<Vec<f32>, PolicyError> {
                    Vec::<f32>::try_from(t.to_device(Device::Cpu).flatten(0, -1)).map_err(
                        |source| PolicyError::Torch {
                            context: "reading the weights",
                            source,
                        },
                    )
                };
                Ok(DenseLayer {
                    inputs: size[1] as usize,
                    outputs: size[0] as usize,
                    weight: to_vec(w)?,
                    bias: to_vec(b)?,
                })
            })
            .collect()
    }

    fn write_layers(&mut self, layers: &[DenseLayer]) -> Result<(), PolicyError> {
        let mut vars = self.vars.variables();
        let device = self.vars.device();
        for (name, layer) in self.layer_names().iter().zip(layers) {
            let w = vars
                .get_mut(&format!("{name}.weight"))
                .ok_or_else(|| PolicyError::Invalid(format!("network has no layer `{name}`")))?;
            let src = Tensor::from_slice(&layer.weight)
                .reshape([layer.outputs as i64, layer.inputs as i64])
                .to_device(device);
            tch::no_grad(|| w.copy_(&src));
            let b = vars
                .get_mut(&format!("{name}.bias"))
                .ok_or_else(|| PolicyError::Invalid(format!("network has no layer `{name}`")))?;
            let src = Tensor::from_slice(&layer.bias).to_device(device);
            tch::no_grad(|| b.copy_(&src));
        }
        Ok(())
    }

    /// Fits the state and action normalisation to the batch (done once, before the first
    /// update): x_std and u_scale are per-coordinate standard deviations floored at 1e-3.
    pub fn fit_normalisation(&mut self, batch: &RegressionBatch) {
        let (dx, du) = (self.snapshot.state_dim, self.snapshot.action_dim);
        let stats = |data: &[f64], d: usize| -> (Vec<f64>, Vec<f64>) {
            let n = (data.len() / d).max(1) as f64;
            let mut mean = vec![0.0; d];
            for row in data.chunks(d) {
                for (m, v) in mean.iter_mut().zip(row) {
                    *m += v / n;
                }
            }
            let mut std = vec![0.0; d];
            for row in data.chunks(d) {
                for ((s, v), m) in std.iter_mut().zip(row).zip(&mean) {
                    *s += (v - m) * (v - m) / n;
                }
            }
            (mean, std.into_iter().map(|v| v.sqrt().max(1e-3)).collect())
        };
        let observations: Vec<f64> = batch
            .states
            .chunks(dx)
            .flat_map(|x| self.snapshot.observe(x))
            .collect();
        let (sm, ss) = stats(&observations, dx);
        let (am, asd) = stats(&batch.targets, du);
        self.snapshot.state_mean = sm;
        self.snapshot.state_std = ss;
        self.snapshot.action_offset = am;
        self.snapshot.action_scale = asd;
        self.normalised = true;
    }

    /// Whether [`PolicyNetwork::fit_normalisation`] has run.
    pub fn is_normalised(&self) -> bool {
        self.normalised
    }

    /// The batch in f32 as the network sees it: normalised observations z_n, and weights
    /// scaled by N / Σ w so that they average one.
    fn regression_rows(&self, batch: &RegressionBatch, total_weight: f64) -> RegressionRows {
        let snapshot = &self.snapshot;
        let n = batch.weights.len();
        let inputs = batch
            .states
            .chunks(snapshot.state_dim)
            .flat_map(|x| {
                snapshot
                    .observe(x)
                    .into_iter()
                    .zip(snapshot.state_mean.iter().zip(&snapshot.state_std))
                    .map(|(v, (m, s))| ((v - m) / s) as f32)
            })
            .collect();
        let to_f32 = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        let scaled: Vec<f64> = batch
            .weights
            .iter()
            .map(|w| w * n as f64 / total_weight)
            .collect();
        RegressionRows {
            state_dim: snapshot.state_dim,
            action_dim: snapshot.action_dim,
            inputs,
            targets: to_f32(&batch.targets),
            precisions: to_f32(&batch.precisions),
            weights: to_f32(&scaled),
            offset: to_f32(&snapshot.action_offset),
            scale: to_f32(&snapshot.action_scale),
        }
    }

    /// One supervised update (BADMM step 2) with a fresh Adam optimiser; returns the final
    /// epoch's mean loss. Afterwards σ² = 1 / diag(mean weighted precision), as in the public
    /// GPS code, and the snapshot holds the new weights.
    pub fn train(
        &mut self,
        batch: &RegressionBatch,
        settings: &FitSettings,
    ) -> Result<f64, PolicyError> {
        self.train_counted(batch, settings).map(|(loss, _)| loss)
    }

    /// [`PolicyNetwork::train`], also returning how many epochs ran (fewer than
    /// `settings.epochs` when early stopping ended the update).
    pub fn train_counted(
        &mut self,
        batch: &RegressionBatch,
        settings: &FitSettings,
    ) -> Result<(f64, usize), PolicyError> {
        let (dx, du) = (self.snapshot.state_dim, self.snapshot.action_dim);
        let n = batch.weights.len();
        if n == 0
            || batch.states.len() != n * dx
            || batch.targets.len() != n * du
            || batch.precisions.len() != n * du * du
        {
            return Err(PolicyError::Invalid(
                "regression batch has inconsistent sizes".into(),
            ));
        }
        let total_weight: f64 = batch.weights.iter().sum();
        if total_weight.is_nan() || total_weight <= 0.0 {
            return Err(PolicyError::Invalid(
                "regression weights sum to zero".into(),
            ));
        }
        let data = self.regression_rows(batch, total_weight);
        let (last_loss, epochs) = self.optimise(&data, settings)?;
        // σ² = 1 / diag(Σ_n w_n P_n / Σ_n w_n).
        let mut mean_precision = vec![0.0; du];
        for (p, w) in batch.precisions.chunks(du * du).zip(&batch.weights) {
            for (i, mp) in mean_precision.iter_mut().enumerate() {
                *mp += w * p[i * du + i] / total_weight;
            }
        }
        self.snapshot.action_variance = mean_precision.iter().map(|p| 1.0 / p).collect();
        if !last_loss.is_finite() {
            return Err(PolicyError::Invalid(format!(
                "training diverged (loss {last_loss})"
            )));
        }
        Ok((last_loss, epochs))
    }

    /// Runs the update's epochs with the network's [`Trainer`] and leaves the new weights in
    /// the snapshot; returns the last epoch's mean loss and the epochs run.
    fn optimise(
        &mut self,
        data: &RegressionRows,
        settings: &FitSettings,
    ) -> Result<(f64, usize), PolicyError> {
        let n = data.weights.len();
        match self.trainer {
            Trainer::Libtorch => {
                let tensors = RegressionTensors::new(data, self.vars.device());
                let mut backend = LibtorchSteps::new(self, tensors, settings)?;
                let result = run_epochs(&mut backend, n, settings)?;
                drop(backend);
                self.snapshot.layers = self.read_layers()?;
                Ok(result)
            }
            Trainer::Native => {
                let layers = self.snapshot.layers.clone();
                let mlp = NativeMlp::new(layers, settings.learning_rate, settings.weight_decay);
                let mut backend = NativeSteps { mlp, data };
                let result = run_epochs(&mut backend, n, settings)?;
                self.snapshot.layers = backend.mlp.layers().to_vec();
                Ok(result)
            }
        }
    }
}

/// A regression batch on the network's device: normalised inputs z_n, targets u_n,
/// precisions P_n, weights w_n scaled to average one, and the action normalisation.
struct RegressionTensors {
    inputs: Tensor,
    targets: Tensor,
    precisions: Tensor,
    weights: Tensor,
    offset: Tensor,
    scale: Tensor,
}

impl RegressionTensors {
    fn new(rows: &RegressionRows, device: Device) -> RegressionTensors {
        let (n, dx, du) = (
            rows.weights.len() as i64,
            rows.state_dim as i64,
            rows.action_dim as i64,
        );
        let tensor = |v: &[f32]| Tensor::from_slice(v).to_device(device);
        RegressionTensors {
            inputs: tensor(&rows.inputs).reshape([n, dx]),
            targets: tensor(&rows.targets).reshape([n, du]),
            precisions: tensor(&rows.precisions).reshape([n, du, du]),
            weights: tensor(&rows.weights),
            offset: tensor(&rows.offset),
            scale: tensor(&rows.scale),
        }
    }
}

/// Rows `0..n` split for early stopping: a held-out share drawn by a generator of its own
/// (seeded from the update's shuffle seed), and the rest, in ascending order, to train on.
fn split_rows(n: usize, stopping: &EarlyStopping, seed: u64) -> (Vec<i64>, Vec<i64>) {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let mut rows: Vec<i64> = (0..n as i64).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x4845_4c44_4f55_5400);
    rows.shuffle(&mut rng);
    let held = ((n as f64 * stopping.validation_fraction).round() as usize).clamp(1, n - 1);
    let mut train = rows[held..].to_vec();
    train.sort_unstable();
    let mut held_out = rows[..held].to_vec();
    held_out.sort_unstable();
    (train, held_out)
}

/// What the epoch loop of a policy update needs of a [`Trainer`].
trait OptimiserSteps {
    /// One Adam step on the minibatch `rows`; returns its loss before the step.
    fn step(&mut self, rows: &[i64]) -> Result<f64, PolicyError>;
    /// The loss on `rows`, without a gradient.
    fn loss(&mut self, rows: &[i64]) -> Result<f64, PolicyError>;
    fn layers(&self) -> Result<Vec<DenseLayer>, PolicyError>;
    fn set_layers(&mut self, layers: &[DenseLayer]) -> Result<(), PolicyError>;
}

/// Adam on minibatches of the `n` rows for `settings.epochs` epochs, in an order seeded by the
/// shuffle seed; with early stopping, on the training share only, stopping once the held-out
/// loss has not improved for `patience` epochs and keeping the weights of its best epoch.
/// Returns the last epoch's mean training loss and the epochs run.
fn run_epochs(
    steps: &mut impl OptimiserSteps,
    n: usize,
    settings: &FitSettings,
) -> Result<(f64, usize), PolicyError> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    // A batch of one row has nothing to hold out: it trains on all of it.
    let stopping = settings.early_stopping.filter(|_| n >= 2);
    let (mut order, held_out) = match &stopping {
        None => ((0..n as i64).collect(), Vec::new()),
        Some(stopping) => split_rows(n, stopping, settings.shuffle_seed),
    };
    let mut best: Option<(f64, Vec<DenseLayer>)> = None;
    let mut since_best = 0;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(settings.shuffle_seed);
    let mut last_loss = f64::NAN;
    let mut epochs = 0;
    for _ in 0..settings.epochs {
        epochs += 1;
        order.shuffle(&mut rng);
        let (mut sum, mut count) = (0.0, 0.0);
        for chunk in order.chunks(settings.batch_size) {
            sum += steps.step(chunk)? * chunk.len() as f64;
            count += chunk.len() as f64;
        }
        last_loss = sum / count;
        let Some(stopping) = &stopping else {
            continue;
        };
        let held = steps.loss(&held_out)?;
        if best.as_ref().is_none_or(|(b, _)| held < *b) {
            best = Some((held, steps.layers()?));
            since_best = 0;
        } else {
            since_best += 1;
            if since_best >= stopping.patience {
                break;
            }
        }
    }
    if let Some((_, layers)) = best {
        steps.set_layers(&layers)?;
    }
    Ok((last_loss, epochs))
}

/// [`Trainer::Libtorch`]: the network's tensors, its Adam optimiser and the batch on its device.
struct LibtorchSteps<'a> {
    net: &'a mut PolicyNetwork,
    optimiser: nn::Optimizer,
    data: RegressionTensors,
}

impl<'a> LibtorchSteps<'a> {
    fn new(
        net: &'a mut PolicyNetwork,
        data: RegressionTensors,
        settings: &FitSettings,
    ) -> Result<LibtorchSteps<'a>, PolicyError> {
        let optimiser = nn::Adam {
            wd: settings.weight_decay,
            ..Default::default()
        }
        .build(&net.vars, settings.learning_rate)
        .map_err(|source| PolicyError::Torch {
            context: "building the optimiser",
            source,
        })?;
        Ok(LibtorchSteps {
            net,
            optimiser,
            data,
        })
    }

    fn index(&self, rows: &[i64]) -> Tensor {
        Tensor::from_slice(rows).to_device(self.net.vars.device())
    }

    /// Σ_rows w_n (μ_θ(x_n) - u_n)ᵀ P_n (μ_θ(x_n) - u_n) / |rows| over the rows `idx`.
    fn rows_loss(&self, idx: &Tensor) -> Tensor {
        let data = &self.data;
        let mean =
            self.net.mlp.forward(&data.inputs.index_select(0, idx)) * &data.scale + &data.offset;
        let diff = mean - data.targets.index_select(0, idx);
        let prec_diff = data
            .precisions
            .index_select(0, idx)
            .matmul(&diff.unsqueeze(-1))
            .squeeze_dim(-1);
        let per_row = (&diff * prec_diff).sum_dim_intlist([1i64].as_slice(), false, Kind::Float);
        (per_row * data.weights.index_select(0, idx)).mean(Kind::Float)
    }
}

impl OptimiserSteps for LibtorchSteps<'_> {
    fn step(&mut self, rows: &[i64]) -> Result<f64, PolicyError> {
        let loss = self.rows_loss(&self.index(rows));
        self.optimiser.backward_step(&loss);
        Ok(loss.double_value(&[]))
    }

    fn loss(&mut self, rows: &[i64]) -> Result<f64, PolicyError> {
        let idx = self.index(rows);
        Ok(tch::no_grad(|| self.rows_loss(&idx)).double_value(&[]))
    }

    fn layers(&self) -> Result<Vec<DenseLayer>, PolicyError> {
        self.net.read_layers()
    }

    fn set_layers(&mut self, layers: &[DenseLayer]) -> Result<(), PolicyError> {
        self.net.write_layers(layers)
    }
}

/// [`Trainer::Native`]: the network's layers under [`NativeMlp`]'s Adam, and the batch.
struct NativeSteps<'a> {
    mlp: NativeMlp,
    data: &'a RegressionRows,
}

impl OptimiserSteps for NativeSteps<'_> {
    fn step(&mut self, rows: &[i64]) -> Result<f64, PolicyError> {
        Ok(self.mlp.step(self.data, rows))
    }

    fn loss(&mut self, rows: &[i64]) -> Result<f64, PolicyError> {
        Ok(self.mlp.loss(self.data, rows))
    }

    fn layers(&self) -> Result<Vec<DenseLayer>, PolicyError> {
        Ok(self.mlp.layers().to_vec())
    }

    fn set_layers(&mut self, layers: &[DenseLayer]) -> Result<(), PolicyError> {
        self.mlp.set_layers(layers);
        Ok(())
    }
}

impl GlobalPolicy for PolicySnapshot {
    fn action_dim(&self) -> usize {
        self.action_dim
    }

    fn mean_action(&self, state: &[f64], action: &mut [f64]) {
        PolicySnapshot::mean_action(self, state, action);
    }

    fn action_variance(&self) -> &[f64] {
        &self.action_variance
    }
}

impl PolicyLearner for PolicyNetwork {
    type Error = PolicyError;
    type Policy = PolicySnapshot;

    fn policy(&self) -> &PolicySnapshot {
        &self.snapshot
    }

    fn is_normalised(&self) -> bool {
        self.normalised
    }

    fn fit_normalisation(&mut self, batch: &RegressionBatch) {
        PolicyNetwork::fit_normalisation(self, batch);
    }

    fn fit(&mut self, batch: &RegressionBatch, settings: &FitSettings) -> Result<f64, PolicyError> {
        self.train(batch, settings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A linear target u = A x + b with identity precisions: training must fit it, and the
    /// snapshot's plain-Rust forward pass must agree with libtorch's.
    #[test]
    fn learns_a_linear_map_and_snapshot_matches_network() {
        let (dx, du, n) = (3, 2, 200);
        let mut states = Vec::new();
        let mut targets = Vec::new();
        for i in 0..n {
            let x = [
                (i as f64 * 0.37).sin(),
                (i as f64 * 0.11).cos(),
                i as f64 / n as f64,
            ];
            targets.push(0.5 * x[0] - x[1] + 0.2);
            targets.push(x[2] * 2.0 - 0.3);
            states.extend_from_slice(&x);
        }
        let mut precisions = Vec::new();
        for _ in 0..n {
            precisions.extend_from_slice(&[1.0, 0.0, 0.0, 4.0]);
        }
        let batch = RegressionBatch {
            states,
            targets,
            precisions,
            weights: vec![1.0; n],
        };
        let mut net = PolicyNetwork::new(dx, du, &[32, 32], 7, "cpu", None).unwrap();
        net.fit_normalisation(&batch);
        let settings = FitSettings {
            epochs: 200,
            batch_size: 32,
            learning_rate: 3e-3,
            weight_decay: 0.0,
            shuffle_seed: 1,
            early_stopping: None,
        };
        let loss = net.train(&batch, &settings).unwrap();
        assert!(loss < 0.01, "loss {loss}");
        let snap = net.snapshot().clone();
        assert!((snap.action_variance[0] - 1.0).abs() < 1e-12);
        assert!((snap.action_variance[1] - 0.25).abs() < 1e-12);
        let mut u = [0.0; 2];
        snap.mean_action(&batch.states[..3], &mut u);
        assert!((u[0] - batch.targets[0]).abs() < 0.1, "{u:?}");
        // Restoring the snapshot gives a network with the same weights.
        let restored = PolicyNetwork::from_snapshot(&snap, "cpu", true).unwrap();
        assert_eq!(restored.snapshot(), &snap);
        assert_eq!(restored.read_layers().unwrap(), snap.layers);
    }

    #[test]
    fn hand_relative_observation_ignores_moving_hand_and_object_together() {
        // State: two markers (x, y, z each) at 0..6, then a pressure, then the mount at 7..10.
        let net = PolicyNetwork::new(
            10,
            1,
            &[4],
            5,
            "cpu",
            Some(HandRelative {
                marker_positions_start: 0,
                markers: 2,
                mount_start: 7,
            }),
        )
        .unwrap();
        let state = [0.1, 0.0, 0.02, -0.05, 0.0, 0.02, 30.0, 0.03, 0.1, 0.2];
        let mut moved = state;
        for i in [0, 3, 7] {
            moved[i] += 0.04;
        }
        let obs = net.snapshot().observe(&state);
        let moved_obs = net.snapshot().observe(&moved);
        assert!(obs
            .iter()
            .zip(&moved_obs)
            .all(|(a, b)| (a - b).abs() < 1e-12));
        assert!((obs[0] - 0.07).abs() < 1e-12 && (obs[5] + 0.18).abs() < 1e-12);
        assert_eq!(&obs[7..], &[0.0; 3]);
        assert_eq!(obs[6], 30.0);
        // Moving the object alone changes what the network sees.
        let mut object_moved = state;
        object_moved[0] += 0.04;
        assert_ne!(obs, net.snapshot().observe(&object_moved));
    }

    /// With early stopping an update trains on part of the rows and ends with its best
    /// held-out epoch's weights: a different network from the full update's, as
    /// deterministic, and still fitting the linear target.
    #[test]
    fn early_stopping_ends_an_update_when_the_held_out_loss_stalls() {
        let n = 400;
        let states: Vec<f64> = (0..n)
            .flat_map(|i| [(i as f64 * 0.37).sin(), i as f64 / n as f64])
            .collect();
        let targets: Vec<f64> = states.chunks(2).map(|x| 0.5 * x[0] - x[1]).collect();
        let batch = RegressionBatch {
            states,
            targets,
            precisions: vec![1.0; n],
            weights: vec![1.0; n],
        };
        let settings = |early_stopping| FitSettings {
            epochs: 300,
            batch_size: 16,
            learning_rate: 3e-3,
            weight_decay: 0.0,
            shuffle_seed: 5,
            early_stopping,
        };
        let stopping = Some(EarlyStopping {
            validation_fraction: 0.2,
            patience: 3,
        });
        let fit = |settings: &FitSettings| {
            let mut net = PolicyNetwork::new(2, 1, &[16], 3, "cpu", None).unwrap();
            net.fit_normalisation(&batch);
            let (_, epochs) = net.train_counted(&batch, settings).unwrap();
            (net.snapshot().clone(), epochs)
        };
        let (early, early_epochs) = fit(&settings(stopping));
        let (full, full_epochs) = fit(&settings(None));
        assert_ne!(early.layers, full.layers, "early stopping changed nothing");
        assert_eq!(full_epochs, 300);
        assert!(early_epochs < 300, "{early_epochs} epochs");
        assert_eq!(fit(&settings(stopping)).0, early);
        let mut u = [0.0];
        early.mean_action(&batch.states[2..4], &mut u);
        assert!(
            (u[0] - batch.targets[1]).abs() < 0.05,
            "{u:?} against {}",
            batch.targets[1]
        );
    }

    /// A batch with the structure of BADMM's: random inputs and targets, symmetric positive
    /// definite precisions that differ by row, and uneven weights.
    fn random_batch(n: usize, dx: usize, du: usize, seed: u64) -> RegressionBatch {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut draw =
            |k: usize| -> Vec<f64> { (0..k).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let states = draw(n * dx);
        let targets = draw(n * du);
        let factors = draw(n * du * du);
        let precisions = factors
            .chunks(du * du)
            .flat_map(|a| {
                // P = A Aᵀ + 0.5 I.
                let mut p = vec![0.0; du * du];
                for i in 0..du {
                    for j in 0..du {
                        p[i * du + j] = (0..du).map(|k| a[i * du + k] * a[j * du + k]).sum::<f64>()
                            + if i == j { 0.5 } else { 0.0 };
                    }
                }
                p
            })
            .collect();
        let weights = draw(n).into_iter().map(|w| 1.5 + w).collect();
        RegressionBatch {
            states,
            targets,
            precisions,
            weights,
        }
    }

    /// The native trainer computes libtorch's loss, gradient and Adam steps: from the same
    /// initial weights, on the same minibatches, both end at the same weights and losses up
    /// to f32 rounding (libtorch's autograd and `torch::optim::Adam` are the reference).
    #[test]
    fn native_trainer_follows_libtorch_autograd_and_adam() {
        let (n, dx, du) = (96, 5, 3);
        let batch = random_batch(n, dx, du, 4);
        let settings = FitSettings {
            epochs: 4,
            batch_size: 20,
            learning_rate: 1e-3,
            weight_decay: 1e-3,
            shuffle_seed: 9,
            early_stopping: None,
        };
        let fit = |trainer: Trainer| {
            let mut net = PolicyNetwork::new(dx, du, &[16, 12], 2, "cpu", None)
                .unwrap()
                .with_trainer(trainer);
            net.fit_normalisation(&batch);
            let mut losses = Vec::new();
            for update in 0..3 {
                let settings = FitSettings {
                    shuffle_seed: settings.shuffle_seed + update,
                    ..settings
                };
                losses.push(net.train(&batch, &settings).unwrap());
            }
            (net.snapshot().clone(), losses)
        };
        let (torch, torch_losses) = fit(Trainer::Libtorch);
        let (native, native_losses) = fit(Trainer::Native);
        for (a, b) in torch_losses.iter().zip(&native_losses) {
            assert!(
                (a - b).abs() <= 1e-5 * a.abs(),
                "losses {torch_losses:?} against {native_losses:?}"
            );
        }
        assert!(torch_losses[2] < torch_losses[0], "{torch_losses:?}");
        let mut largest = 0.0f32;
        for (t, m) in torch.layers.iter().zip(&native.layers) {
            for (a, b) in t
                .weight
                .iter()
                .chain(&t.bias)
                .zip(m.weight.iter().chain(&m.bias))
            {
                largest = largest.max((a - b).abs());
            }
        }
        assert!(largest < 1e-5, "weights differ by up to {largest}");
        assert_ne!(
            torch.layers,
            PolicyNetwork::new(dx, du, &[16, 12], 2, "cpu", None)
                .unwrap()
                .snapshot()
                .layers
        );
        assert_eq!(torch.action_variance, native.action_variance);
    }

    /// Early stopping keeps the best held-out epoch with either trainer, and both stop after
    /// the same number of epochs on a batch whose held-out loss stalls clearly.
    #[test]
    fn native_trainer_early_stopping_matches_libtorch() {
        let batch = random_batch(200, 4, 2, 6);
        let settings = FitSettings {
            epochs: 300,
            batch_size: 32,
            learning_rate: 1e-2,
            weight_decay: 0.0,
            shuffle_seed: 3,
            early_stopping: Some(EarlyStopping {
                validation_fraction: 0.25,
                patience: 5,
            }),
        };
        let fit = |trainer: Trainer| {
            let mut net = PolicyNetwork::new(4, 2, &[32], 8, "cpu", None)
                .unwrap()
                .with_trainer(trainer);
            net.fit_normalisation(&batch);
            net.train_counted(&batch, &settings).unwrap().1
        };
        let (torch, native) = (fit(Trainer::Libtorch), fit(Trainer::Native));
        assert!(torch < 300, "random targets never stalled ({torch} epochs)");
        assert_eq!(torch, native);
    }

    #[test]
    fn training_is_deterministic() {
        let batch = RegressionBatch {
            states: (0..40).map(|i| i as f64 / 10.0).collect(),
            targets: (0..20).map(|i| (i as f64).sin()).collect(),
            precisions: vec![1.0; 20],
            weights: vec![1.0; 20],
        };
        let settings = FitSettings {
            epochs: 5,
            batch_size: 8,
            learning_rate: 1e-3,
            weight_decay: 1e-4,
            shuffle_seed: 3,
            early_stopping: None,
        };
        let run = |trainer| {
            let mut net = PolicyNetwork::new(2, 1, &[8], 11, "cpu", None)
                .unwrap()
                .with_trainer(trainer);
            net.fit_normalisation(&batch);
            net.train(&batch, &settings).unwrap();
            net.snapshot().clone()
        };
        for trainer in [Trainer::Libtorch, Trainer::Native] {
            assert_eq!(run(trainer), run(trainer));
        }
    }
}
