//! [`Trainer::Libtorch`](crate::Trainer::Libtorch): the MLP as libtorch variables on the CPU
//! or on CUDA ([`TorchMlp`]), and an update's steps with libtorch's autograd and Adam.

use tch::nn::{self, Module, OptimizerConfig};
use tch::{Device, Kind, Tensor};

use gps::FitSettings;

use crate::epochs::{run_epochs, OptimiserSteps, RegressionRows};
use crate::error::PolicyError;
use crate::snapshot::DenseLayer;

/// The trainable network's libtorch side: the variables on their device and the layers.
pub(crate) struct TorchMlp {
    vars: nn::VarStore,
    mlp: nn::Sequential,
    hidden: Vec<usize>,
}

/// libtorch's device of `device`; CUDA is an error when libtorch sees no CUDA device.
fn torch_device(device: crate::Device) -> Result<Device, PolicyError> {
    match device {
        crate::Device::Cpu => Ok(Device::Cpu),
        crate::Device::Cuda if tch::Cuda::is_available() => Ok(Device::Cuda(0)),
        crate::Device::Cuda => Err(PolicyError::Invalid(
            "policy.device = \"cuda\" but no CUDA device is available to libtorch".into(),
        )),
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

impl TorchMlp {
    /// The MLP dX-hidden-dU on `device`, with libtorch's initial weights (which the caller
    /// overwrites).
    pub(crate) fn new(
        state_dim: usize,
        action_dim: usize,
        hidden: &[usize],
        device: crate::Device,
    ) -> Result<TorchMlp, PolicyError> {
        let device = torch_device(device)?;
        let vars = nn::VarStore::new(device);
        let mlp = build_mlp(&vars.root(), state_dim, action_dim, hidden);
        Ok(TorchMlp {
            vars,
            mlp,
            hidden: hidden.to_vec(),
        })
    }

    /// The variables' layer names: `hidden0`, `hidden1`, ..., `output`.
    fn layer_names(&self) -> Vec<String> {
        (0..self.hidden.len())
            .map(|i| format!("hidden{i}"))
            .chain(std::iter::once("output".to_string()))
            .collect()
    }

    /// The variables' weights and biases, copied to the CPU.
    pub(crate) fn read_layers(&self) -> Result<Vec<DenseLayer>, PolicyError> {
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

    /// Overwrites the variables with `layers`, outside autograd.
    pub(crate) fn write_layers(&mut self, layers: &[DenseLayer]) -> Result<(), PolicyError> {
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

    /// Runs one update's epochs ([`run_epochs`]) with a fresh Adam optimiser on the variables;
    /// returns the last epoch's mean loss and the epochs run. The new weights stay in the
    /// variables ([`TorchMlp::read_layers`]).
    pub(crate) fn optimise(
        &mut self,
        data: &RegressionRows,
        settings: &FitSettings,
    ) -> Result<(f64, usize), PolicyError> {
        let n = data.weights.len();
        let tensors = RegressionTensors::new(data, self.vars.device());
        let mut backend = LibtorchSteps::new(self, tensors, settings)?;
        run_epochs(&mut backend, n, settings)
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

/// [`Trainer::Libtorch`](crate::Trainer::Libtorch)'s steps: the MLP's variables, their Adam
/// optimiser and the batch on their device.
struct LibtorchSteps<'a> {
    net: &'a mut TorchMlp,
    optimiser: nn::Optimizer,
    data: RegressionTensors,
}

impl<'a> LibtorchSteps<'a> {
    fn new(
        net: &'a mut TorchMlp,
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
