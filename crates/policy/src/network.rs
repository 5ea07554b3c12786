//! [`PolicyNetwork`], the trainable policy (gps's [`PolicyLearner`]): the snapshot it updates,
//! its normalisation, fitted once, and one update (BADMM step 2, MDGPS's S-step) run by its
//! [`Trainer`]; σ² from the batch's precisions afterwards.

use serde::{Deserialize, Serialize};

use gps::{FitSettings, PolicyLearner, RegressionBatch};

use crate::device::Device;
use crate::epochs::RegressionRows;
use crate::error::PolicyError;
#[cfg(feature = "libtorch")]
use crate::libtorch::TorchMlp;
use crate::native_mlp;
use crate::snapshot::{DenseLayer, HandRelative, PolicySnapshot, POLICY_FORMAT_VERSION};

/// The trainable network: the policy as plain data, updated by its trainer, plus (with the
/// `libtorch` feature) the libtorch MLP that [`Trainer::Libtorch`] steps.
pub struct PolicyNetwork {
    snapshot: PolicySnapshot,
    /// Whether the normalisation has been fitted (at the first update).
    normalised: bool,
    /// What runs the updates' optimiser steps.
    trainer: Trainer,
    /// The layers as libtorch variables on `policy.device`, holding the snapshot's weights.
    #[cfg(feature = "libtorch")]
    torch: TorchMlp,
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

/// Refuses what only libtorch provides when the crate is built without it.
#[cfg(not(feature = "libtorch"))]
fn check_device_without_libtorch(device: Device) -> Result<(), PolicyError> {
    match device {
        Device::Cpu => Ok(()),
        Device::Cuda => Err(PolicyError::Invalid(
            "policy.device = \"cuda\" needs libtorch (gps-policy built without its `libtorch` feature)"
                .into(),
        )),
    }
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
        device: Device,
        hand_relative: Option<HandRelative>,
    ) -> Result<PolicyNetwork, PolicyError> {
        #[cfg(feature = "libtorch")]
        let torch = TorchMlp::new(state_dim, action_dim, hidden, device)?;
        #[cfg(not(feature = "libtorch"))]
        check_device_without_libtorch(device)?;
        let mut net = PolicyNetwork {
            #[cfg(feature = "libtorch")]
            torch,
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
        #[cfg(feature = "libtorch")]
        net.torch.write_layers(&layers)?;
        net.snapshot.layers = layers;
        Ok(net)
    }

    /// A network holding exactly the weights of `snapshot` (for resuming training), whose
    /// normalisation was fitted if `normalised`.
    pub fn from_snapshot(
        snapshot: &PolicySnapshot,
        device: Device,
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
        #[cfg(feature = "libtorch")]
        net.torch.write_layers(&snapshot.layers)?;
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
        match self.trainer {
            #[cfg(feature = "libtorch")]
            Trainer::Libtorch => {
                let result = self.torch.optimise(data, settings)?;
                self.snapshot.layers = self.torch.read_layers()?;
                Ok(result)
            }
            #[cfg(not(feature = "libtorch"))]
            Trainer::Libtorch => Err(PolicyError::Invalid(
                "policy.trainer = \"libtorch\" needs libtorch (gps-policy built without its `libtorch` feature)"
                    .into(),
            )),
            Trainer::Native => native_mlp::optimise(&mut self.snapshot.layers, data, settings),
        }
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
    #[cfg(feature = "libtorch")]
    use gps::EarlyStopping;

    /// A linear target u = A x + b with identity precisions: training must fit it, and the
    /// snapshot's plain-Rust forward pass must agree with libtorch's.
    #[cfg(feature = "libtorch")]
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
        let mut net = PolicyNetwork::new(dx, du, &[32, 32], 7, Device::Cpu, None).unwrap();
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
        let restored = PolicyNetwork::from_snapshot(&snap, Device::Cpu, true).unwrap();
        assert_eq!(restored.snapshot(), &snap);
        assert_eq!(restored.torch.read_layers().unwrap(), snap.layers);
    }

    #[test]
    fn hand_relative_observation_ignores_moving_hand_and_object_together() {
        // State: two markers (x, y, z each) at 0..6, then a pressure, then the mount at 7..10.
        let net = PolicyNetwork::new(
            10,
            1,
            &[4],
            5,
            Device::Cpu,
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
    #[cfg(feature = "libtorch")]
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
            let mut net = PolicyNetwork::new(2, 1, &[16], 3, Device::Cpu, None).unwrap();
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
    #[cfg(feature = "libtorch")]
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
    #[cfg(feature = "libtorch")]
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
            let mut net = PolicyNetwork::new(dx, du, &[16, 12], 2, Device::Cpu, None)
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
            PolicyNetwork::new(dx, du, &[16, 12], 2, Device::Cpu, None)
                .unwrap()
                .snapshot()
                .layers
        );
        assert_eq!(torch.action_variance, native.action_variance);
    }

    /// Early stopping keeps the best held-out epoch with either trainer, and both stop after
    /// the same number of epochs on a batch whose held-out loss stalls clearly.
    #[cfg(feature = "libtorch")]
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
            let mut net = PolicyNetwork::new(4, 2, &[32], 8, Device::Cpu, None)
                .unwrap()
                .with_trainer(trainer);
            net.fit_normalisation(&batch);
            net.train_counted(&batch, &settings).unwrap().1
        };
        let (torch, native) = (fit(Trainer::Libtorch), fit(Trainer::Native));
        assert!(torch < 300, "random targets never stalled ({torch} epochs)");
        assert_eq!(torch, native);
    }

    #[cfg(feature = "libtorch")]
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
            let mut net = PolicyNetwork::new(2, 1, &[8], 11, Device::Cpu, None)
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
