//! The policy's regression step without libtorch: a ReLU MLP's forward pass, the gradient of
//! BADMM's precision-weighted loss, and Adam, on f32 buffers allocated once per update.
//!
//! Why: the valve network (29-64-64-7) at batch 64 costs about 2 MFLOP a step, which libtorch
//! spends about a hundred dispatched calls on; here a step of a two-hidden-layer network is
//! eight `sgemm` calls (`matrixmultiply`, single-threaded, so a step is a function of its
//! inputs and the CPU kind) and a few loops. It computes what the libtorch trainer
//! (`libtorch.rs`) computes, in the same order of steps; the sums are ordered differently, so
//! the two agree to rounding, not to the bit (checked in [`crate::network`]'s tests against
//! libtorch's autograd and Adam).
//!
//! For a minibatch B of rows n with normalised input z_n, network output y_n = MLP(z_n),
//! action μ_n = o + s ⊙ y_n, target u_n, precision P_n and weight w_n:
//!
//!   L = (1/|B|) Σ_n w_n (μ_n - u_n)ᵀ P_n (μ_n - u_n),
//!   ∂L/∂y_n = s ⊙ (w_n/|B|) (P_n + P_nᵀ)(μ_n - u_n),
//!
//! back-propagated through the layers (ReLU's gradient is 1 where its output is positive).
//! Adam is libtorch's (L2 weight decay added to the gradient, bias-corrected moments):
//!
//!   g ← g + λθ,  m ← β₁m + (1-β₁)g,  v ← β₂v + (1-β₂)g²,
//!   θ ← θ - (α / (1-β₁ᵗ)) m / (√v / √(1-β₂ᵗ) + ε).

use gps::FitSettings;

use crate::epochs::{run_epochs, OptimiserSteps, RegressionRows};
use crate::error::PolicyError;
use crate::snapshot::DenseLayer;

/// Adam's constants: libtorch's defaults, which tch's `nn::Adam` uses.
const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const EPSILON: f32 = 1e-8;

/// Adam's moments of one parameter array.
#[derive(Debug, Clone)]
struct Moments {
    m: Vec<f32>,
    v: Vec<f32>,
}

impl Moments {
    fn zeros(n: usize) -> Moments {
        Moments {
            m: vec![0.0; n],
            v: vec![0.0; n],
        }
    }
}

/// An MLP being trained by Adam: its layers, their gradients and moments, and the activation
/// buffers of one minibatch.
pub struct NativeMlp {
    layers: Vec<DenseLayer>,
    learning_rate: f64,
    weight_decay: f32,
    steps: i32,
    weight_grads: Vec<Vec<f32>>,
    bias_grads: Vec<Vec<f32>>,
    weight_moments: Vec<Moments>,
    bias_moments: Vec<Moments>,
    /// activations[0] is the gathered input, activations[l + 1] the output of layer l.
    activations: Vec<Vec<f32>>,
    /// The loss's gradient with respect to the current layer's output, and its input.
    delta: Vec<f32>,
    delta_in: Vec<f32>,
    /// μ_n - u_n of the row being summed, dU.
    residual: Vec<f32>,
}

impl NativeMlp {
    /// Starts Adam (zero moments, step 0) from `layers`.
    pub fn new(layers: Vec<DenseLayer>, learning_rate: f64, weight_decay: f64) -> NativeMlp {
        let zeros = |n: usize| vec![0.0f32; n];
        NativeMlp {
            weight_grads: layers.iter().map(|l| zeros(l.weight.len())).collect(),
            bias_grads: layers.iter().map(|l| zeros(l.bias.len())).collect(),
            weight_moments: layers
                .iter()
                .map(|l| Moments::zeros(l.weight.len()))
                .collect(),
            bias_moments: layers
                .iter()
                .map(|l| Moments::zeros(l.bias.len()))
                .collect(),
            activations: vec![Vec::new(); layers.len() + 1],
            delta: Vec::new(),
            delta_in: Vec::new(),
            residual: vec![0.0; layers.last().map_or(0, |l| l.outputs)],
            layers,
            learning_rate,
            weight_decay: weight_decay as f32,
            steps: 0,
        }
    }

    /// The current layers.
    pub fn layers(&self) -> &[DenseLayer] {
        &self.layers
    }

    /// Replaces the weights (not Adam's moments), as restoring a best epoch does.
    pub fn set_layers(&mut self, layers: &[DenseLayer]) {
        self.layers = layers.to_vec();
    }

    /// L on `rows`, without changing anything but the activation buffers.
    pub fn loss(&mut self, data: &RegressionRows, rows: &[i64]) -> f64 {
        self.forward(data, rows);
        self.loss_and_output_gradient(data, rows, false)
    }

    /// One Adam step on the minibatch `rows`; returns L before the step.
    pub fn step(&mut self, data: &RegressionRows, rows: &[i64]) -> f64 {
        self.forward(data, rows);
        let loss = self.loss_and_output_gradient(data, rows, true);
        self.backward(rows.len());
        self.adam();
        loss
    }

    /// Gathers the rows' inputs and runs every layer, ReLU after all but the last.
    fn forward(&mut self, data: &RegressionRows, rows: &[i64]) {
        let (b, dx) = (rows.len(), data.state_dim);
        let input = &mut self.activations[0];
        input.clear();
        for &r in rows {
            let r = r as usize;
            input.extend_from_slice(&data.inputs[r * dx..(r + 1) * dx]);
        }
        let last = self.layers.len() - 1;
        for (l, layer) in self.layers.iter().enumerate() {
            let (before, after) = self.activations.split_at_mut(l + 1);
            let (x, y) = (&before[l], &mut after[0]);
            y.clear();
            for _ in 0..b {
                y.extend_from_slice(&layer.bias);
            }
            // y[B, o] += x[B, i] · Wᵀ, W row-major [o, i].
            let (i, o) = (layer.inputs, layer.outputs);
            gemm(b, i, o, x, (i, 1), &layer.weight, (1, i), 1.0, y, o);
            if l < last {
                y.iter_mut().for_each(|v| *v = v.max(0.0));
            }
        }
    }

    /// L from the last forward pass; with `gradient`, also writes ∂L/∂y into `delta`.
    fn loss_and_output_gradient(
        &mut self,
        data: &RegressionRows,
        rows: &[i64],
        gradient: bool,
    ) -> f64 {
        let du = data.action_dim;
        let b = rows.len() as f32;
        let output = &self.activations[self.layers.len()];
        if gradient {
            self.delta.clear();
            self.delta.resize(rows.len() * du, 0.0);
        }
        let diff = &mut self.residual;
        let mut total = 0.0f32;
        for (k, &r) in rows.iter().enumerate() {
            let r = r as usize;
            let y = &output[k * du..(k + 1) * du];
            let u = &data.targets[r * du..(r + 1) * du];
            for j in 0..du {
                diff[j] = y[j] * data.scale[j] + data.offset[j] - u[j];
            }
            let p = &data.precisions[r * du * du..(r + 1) * du * du];
            let w = data.weights[r];
            let mut row_loss = 0.0f32;
            for j in 0..du {
                let pd: f32 = (0..du).map(|c| p[j * du + c] * diff[c]).sum();
                row_loss += diff[j] * pd;
            }
            total += w * row_loss;
            if gradient {
                let g = &mut self.delta[k * du..(k + 1) * du];
                for j in 0..du {
                    let sym: f32 = (0..du)
                        .map(|c| (p[j * du + c] + p[c * du + j]) * diff[c])
                        .sum();
                    g[j] = data.scale[j] * w * sym / b;
                }
            }
        }
        (total / b) as f64
    }

    /// Back-propagates `delta` (∂L/∂y of the last layer) into every layer's gradients.
    fn backward(&mut self, b: usize) {
        for l in (0..self.layers.len()).rev() {
            let layer = &self.layers[l];
            let (i, o) = (layer.inputs, layer.outputs);
            let x = &self.activations[l];
            // ∂L/∂W [o, i] = δᵀ[o, B] · x[B, i]; ∂L/∂b = Σ_rows δ.
            let grad_w = &mut self.weight_grads[l];
            gemm(o, b, i, &self.delta, (1, o), x, (i, 1), 0.0, grad_w, i);
            let grad_b = &mut self.bias_grads[l];
            grad_b.fill(0.0);
            for row in self.delta.chunks(o) {
                grad_b.iter_mut().zip(row).for_each(|(g, d)| *g += d);
            }
            if l == 0 {
                break;
            }
            // ∂L/∂x [B, i] = δ[B, o] · W[o, i], zero where the ReLU before was inactive.
            self.delta_in.clear();
            self.delta_in.resize(b * i, 0.0);
            gemm(
                b,
                o,
                i,
                &self.delta,
                (o, 1),
                &layer.weight,
                (i, 1),
                0.0,
                &mut self.delta_in,
                i,
            );
            for (d, a) in self.delta_in.iter_mut().zip(x) {
                if *a <= 0.0 {
                    *d = 0.0;
                }
            }
            std::mem::swap(&mut self.delta, &mut self.delta_in);
        }
    }

    /// One Adam step of every parameter array.
    fn adam(&mut self) {
        self.steps += 1;
        let bias_correction1 = 1.0 - BETA1.powi(self.steps);
        let bias_correction2 = 1.0 - BETA2.powi(self.steps);
        let update = Update {
            step_size: (self.learning_rate / bias_correction1) as f32,
            root_correction2: bias_correction2.sqrt() as f32,
            weight_decay: self.weight_decay,
        };
        for (l, layer) in self.layers.iter_mut().enumerate() {
            update.apply(
                &mut layer.weight,
                &mut self.weight_grads[l],
                &mut self.weight_moments[l],
            );
            update.apply(
                &mut layer.bias,
                &mut self.bias_grads[l],
                &mut self.bias_moments[l],
            );
        }
    }
}

/// Runs one update's epochs ([`run_epochs`]) with [`crate::Trainer::Native`], from `layers`
/// with fresh Adam moments, and leaves the new weights in `layers`; returns the last epoch's
/// mean loss and the epochs run.
pub fn optimise(
    layers: &mut Vec<DenseLayer>,
    data: &RegressionRows,
    settings: &FitSettings,
) -> Result<(f64, usize), PolicyError> {
    let n = data.weights.len();
    let mlp = NativeMlp::new(
        layers.clone(),
        settings.learning_rate,
        settings.weight_decay,
    );
    let mut backend = NativeSteps { mlp, data };
    let result = run_epochs(&mut backend, n, settings)?;
    *layers = backend.mlp.layers().to_vec();
    Ok(result)
}

/// [`crate::Trainer::Native`]: the network's layers under [`NativeMlp`]'s Adam, and the batch.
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

/// The scalars of one Adam step.
struct Update {
    step_size: f32,
    root_correction2: f32,
    weight_decay: f32,
}

impl Update {
    fn apply(&self, theta: &mut [f32], grad: &mut [f32], moments: &mut Moments) {
        let (b1, b2) = (BETA1 as f32, BETA2 as f32);
        for (((t, g), m), v) in theta
            .iter_mut()
            .zip(grad.iter_mut())
            .zip(moments.m.iter_mut())
            .zip(moments.v.iter_mut())
        {
            if self.weight_decay != 0.0 {
                *g += self.weight_decay * *t;
            }
            *m = *m * b1 + (1.0 - b1) * *g;
            *v = *v * b2 + (1.0 - b2) * *g * *g;
            let denom = v.sqrt() / self.root_correction2 + EPSILON;
            *t -= self.step_size * *m / denom;
        }
    }
}

/// C[m, n] = A[m, k] · B[k, n] + beta C, A and B given by (row, column) strides, C row-major
/// with `ldc` columns.
#[allow(clippy::too_many_arguments)]
fn gemm(
    m: usize,
    k: usize,
    n: usize,
    a: &[f32],
    a_strides: (usize, usize),
    b: &[f32],
    b_strides: (usize, usize),
    beta: f32,
    c: &mut [f32],
    ldc: usize,
) {
    let last = |rows: usize, cols: usize, (rs, cs): (usize, usize)| {
        (rows.max(1) - 1) * rs + (cols.max(1) - 1) * cs
    };
    assert!(m == 0 || k == 0 || last(m, k, a_strides) < a.len());
    assert!(k == 0 || n == 0 || last(k, n, b_strides) < b.len());
    assert!(m == 0 || n == 0 || last(m, n, (ldc, 1)) < c.len());
    // SAFETY: the asserts above keep every element sgemm reads or writes inside the slices,
    // and `c` is borrowed mutably, so it aliases neither `a` nor `b`.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            1.0,
            a.as_ptr(),
            a_strides.0 as isize,
            a_strides.1 as isize,
            b.as_ptr(),
            b_strides.0 as isize,
            b_strides.1 as isize,
            beta,
            c.as_mut_ptr(),
            ldc as isize,
            1,
        );
    }
}
