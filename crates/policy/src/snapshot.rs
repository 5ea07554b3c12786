//! [`PolicySnapshot`], a trained policy as plain data (`policy.json`): its layers, the state
//! and action normalisation, the action variance and the observation; its plain-Rust forward
//! pass, which rollouts and evaluation run (no libtorch, thread-safe, deterministic).

use serde::{Deserialize, Serialize};

use gps::GlobalPolicy;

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
