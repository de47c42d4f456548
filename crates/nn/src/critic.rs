//! The value network PPO trains next to a policy: `V(s)` from the observation, normalised by
//! the *policy's* RunningNorm (one normaliser per run, so the critic sees what the actor sees
//! and the checkpoint has one set of statistics).
//!
//! Architecture, flybody's critic family (its `LayerNormMLP` torso; flybody's walking critic
//! is 512-512-256 with LayerNorm), the same layer pattern as the MLP policy:
//!
//! ```text
//! y = tanh(LayerNorm(Linear(x)))        first hidden layer (no LayerNorm if layer_norm = false)
//! y = elu(Linear(y))                    every further hidden layer
//! V = Linear(y) -> 1                    the value, [B]
//! ```
//!
//! Layers use PyTorch's default initialisation ([`Linear::new`]). The network has its own
//! [`VarStore`], separate from the policy's, so it gets its own optimiser and learning rate;
//! its parameters are drawn from libtorch's generator seeded with the network's own seed
//! under [`global_rng_lock`], so the same seed gives the same network in any thread.
//! Stored as safetensors, every tensor under `value/` (e.g. `value/hidden.0.weight`,
//! `value/layer_norm.weight`, `value/out.bias`).

use crate::layers::{LayerNorm, Linear};
use crate::policy::{global_rng_lock, warm_up_kernels};
use crate::snapshot::write_atomically;
use anyhow::{ensure, Context, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use tch::nn::VarStore;
use tch::Tensor;

/// The value network's architecture.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ValueConfig {
    /// Hidden widths (flybody: [512, 512, 256]); at least one.
    pub hidden: Vec<usize>,
    /// LayerNorm after the first hidden layer (flybody: true).
    pub layer_norm: bool,
}

/// `V(s)`: observation (already normalised) in, one value per environment out.
pub struct ValueNet {
    cfg: ValueConfig,
    obs_dim: usize,
    vs: VarStore,
    layers: Vec<Linear>,
    ln: Option<LayerNorm>,
    out: Linear,
}

/// The prefix of every stored tensor name.
const PREFIX: &str = "value/";

impl ValueNet {
    /// Builds the network for `obs_dim` inputs, parameters drawn with `seed`.
    pub fn new(obs_dim: usize, cfg: &ValueConfig, seed: u64) -> Result<ValueNet> {
        ensure!(obs_dim > 0, "ValueNet: obs_dim must be positive");
        ensure!(!cfg.hidden.is_empty() && cfg.hidden.iter().all(|&w| w > 0), "ValueNet: at least one hidden layer, all widths positive ({:?})", cfg.hidden);
        warm_up_kernels();
        let _rng = global_rng_lock();
        tch::manual_seed(seed as i64);
        let vs = VarStore::new(tch::Device::Cpu);
        let root = vs.root();
        let mut layers = Vec::new();
        let mut fan_in = obs_dim;
        for (i, &w) in cfg.hidden.iter().enumerate() {
            layers.push(Linear::new(&root / "hidden" / i, fan_in, w));
            fan_in = w;
        }
        let ln = cfg.layer_norm.then(|| LayerNorm::new(&root / "layer_norm", cfg.hidden[0]));
        let out = Linear::new(&root / "out", fan_in, 1);
        Ok(ValueNet { cfg: cfg.clone(), obs_dim, vs, layers, ln, out })
    }

    /// Moves the parameters to `device` (in place); [`ValueNet::forward`] then takes its input
    /// on any device and returns `[B]` on `device`.
    pub fn to_device(&mut self, device: tch::Device) {
        self.vs.set_device(device);
    }

    /// The architecture it was built from.
    pub fn config(&self) -> &ValueConfig {
        &self.cfg
    }

    /// Input width.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// `V` for normalised observations `[B, obs_dim]` (moved to the network's device): `[B]`.
    pub fn forward(&self, norm_obs: &Tensor) -> Tensor {
        let x = norm_obs.to_device(self.vs.device()).to_kind(self.out.ws.kind());
        let mut y = self.layers[0].forward(&x);
        if let Some(ln) = &self.ln {
            y = ln.forward(&y);
        }
        y = y.tanh();
        for l in &self.layers[1..] {
            y = l.forward(&y).elu();
        }
        self.out.forward(&y).squeeze_dim(-1)
    }

    /// The parameters (for the value optimiser).
    pub fn var_store(&self) -> &VarStore {
        &self.vs
    }

    /// Every parameter, detached, named `value/{path}`, sorted by name.
    pub fn named_tensors(&self) -> Vec<(String, Tensor)> {
        let mut v: Vec<(String, Tensor)> = self.vs.variables().into_iter().map(|(k, t)| (format!("{PREFIX}{k}"), t.detach())).collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    /// Copies every parameter from `get("value/{path}")`. All are checked (present, same shape
    /// and dtype) before any is changed, so an error leaves the network as it was.
    pub fn load_named(&mut self, get: &dyn Fn(&str) -> Option<Tensor>) -> Result<()> {
        let vars = self.vs.variables();
        let mut src = Vec::with_capacity(vars.len());
        for (k, v) in &vars {
            let name = format!("{PREFIX}{k}");
            let t = get(&name).with_context(|| format!("no tensor `{name}`"))?;
            ensure!(t.size() == v.size() && t.kind() == v.kind(), "`{name}`: {:?} {:?}, the network's {:?} {:?}", t.size(), t.kind(), v.size(), v.kind());
            src.push((v, t));
        }
        tch::no_grad(|| {
            for (v, t) in &src {
                v.shallow_clone().copy_(t);
            }
        });
        Ok(())
    }

    /// Writes the parameters as one safetensors file (atomically).
    pub fn save(&self, path: &Path) -> Result<()> {
        let tensors = self.named_tensors();
        write_atomically(path, |tmp| Ok(Tensor::write_safetensors(&tensors, tmp)?))
    }

    /// Reads parameters written by [`ValueNet::save`] into this network (same architecture);
    /// a file with missing, extra or mis-shaped tensors is refused and changes nothing.
    pub fn load(&mut self, path: &Path) -> Result<()> {
        let stored: BTreeMap<String, Tensor> = Tensor::read_safetensors(path).with_context(|| format!("reading {}", path.display()))?.into_iter().collect();
        let n = self.vs.variables().len();
        ensure!(stored.len() == n, "{}: {} tensors, the network has {n}", path.display(), stored.len());
        self.load_named(&|k| stored.get(k).map(|t| t.shallow_clone())).with_context(|| format!("loading {}", path.display()))
    }
}
