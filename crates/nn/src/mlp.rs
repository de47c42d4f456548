//! The MLP baseline (paper Sec. 4.1: "an MLP with four 512-unit hidden layers"; the layer
//! pattern of the flybody expert, App. A: the first layer Linear -> LayerNorm -> tanh, then
//! Linear -> ELU), with the same RunningNorm and Gaussian head as FlyGM. Feed-forward: it has
//! no state, so `reset` and friends do nothing.

pub use crate::model_config::MlpConfig;
use crate::layers::{GaussianHead, LayerNorm, Linear};
use crate::policy::{Gaussian, ModelConfig, Policy, PolicyConfig, PolicyCore};
use crate::running_norm::RunningNorm;
use anyhow::{bail, ensure, Result};
use tch::Tensor;

/// The MLP policy.
pub struct Mlp {
    core: PolicyCore,
    layers: Vec<Linear>,
    ln: LayerNorm,
    head: GaussianHead,
}

impl Mlp {
    /// Builds the model (parameters from libtorch's current generator state).
    pub fn new(cfg: PolicyConfig, norm: RunningNorm) -> Result<Self> {
        let ModelConfig::Mlp(m) = &cfg.model else { bail!("Mlp::new: not an MLP config") };
        ensure!(!m.hidden.is_empty(), "MLP: at least one hidden layer");
        let core = PolicyCore::new(cfg.clone(), norm);
        let root = core.vs.root();
        let mut layers = Vec::new();
        let mut fan_in = cfg.obs_dim;
        for (i, &w) in m.hidden.iter().enumerate() {
            layers.push(Linear::new(&root / "hidden" / i, fan_in, w));
            fan_in = w;
        }
        let ln = LayerNorm::new(&root / "layer_norm", m.hidden[0]);
        let head = GaussianHead::new(&root / "head", fan_in, cfg.act_dim, cfg.min_std);
        Ok(Mlp { core, layers, ln, head })
    }
}

impl Policy for Mlp {
    fn step(&mut self, obs: &Tensor) -> Gaussian {
        let x = self.core.observe(obs, self.layers[0].ws.kind());
        let mut y = self.ln.forward(&self.layers[0].forward(&x)).tanh();
        for l in &self.layers[1..] {
            y = l.forward(&y).elu();
        }
        let (mean, std) = self.head.forward(&y);
        Gaussian { mean, std }
    }
    fn reset(&mut self) {}
    fn reset_where(&mut self, _done: &[bool]) {}
    fn detach_state(&mut self) {}
    fn state(&self) -> Vec<Tensor> {
        Vec::new()
    }
    fn set_state(&mut self, _s: Vec<Tensor>) {}
    fn initial_state(&self, _b: usize) -> Vec<Tensor> {
        Vec::new()
    }
    fn state_batch_dims(&self) -> Vec<i64> {
        Vec::new()
    }
    fn to_device(&mut self, device: tch::Device) {
        self.core.to_device(device);
    }
    fn core(&self) -> &PolicyCore {
        &self.core
    }
    fn core_mut(&mut self) -> &mut PolicyCore {
        &mut self.core
    }
}
