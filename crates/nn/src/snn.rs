//! The spiking baseline (paper App. F): the network of SpikingJelly's `activation_based`
//! module the paper describes, `Linear(obs -> 32) -> LIF -> Linear(32 -> 512) -> LIF ->
//! [Linear(512 -> 512) -> LIF] x 3`, then non-spiking linear heads (mean; softplus std), behind
//! the same RunningNorm.
//!
//! LIF as SpikingJelly's `LIFNode` defaults (`decay_input`, hard reset, reset not detached):
//! `v <- v + (x - (v - v_reset)) / tau`, `s = Heaviside(v - v_threshold)`,
//! `v <- s v_reset + (1 - s) v`. The spike's gradient is the arctangent surrogate
//! (`surrogate.ATan(alpha)`): `d s / d u = (alpha / 2) / (1 + (pi/2 alpha u)^2)`, written as
//! `s = H(u) + g(u) - stopgrad(g(u))` with `g(u) = atan(pi/2 alpha u) / pi + 1/2`, so the forward
//! value is exactly the step and the backward is `g'`. Membrane potentials are the recurrent
//! state: carried across control steps, cleared per sequence / episode.

pub use crate::model_config::SnnConfig;
use crate::layers::{GaussianHead, Linear};
use crate::policy::{Gaussian, ModelConfig, Policy, PolicyConfig, PolicyCore};
use crate::running_norm::RunningNorm;
use anyhow::{bail, ensure, Result};
use std::f64::consts::PI;
use tch::Tensor;

/// `Heaviside(u)` forward, arctangent surrogate backward.
pub fn spike(u: &Tensor, alpha: f64) -> Tensor {
    let g = (u * (PI / 2.0 * alpha)).atan() / PI + 0.5;
    u.ge(0.0).to_kind(u.kind()) + &g - g.detach()
}

/// The SNN policy.
pub struct Snn {
    core: PolicyCore,
    s: SnnConfig,
    layers: Vec<Linear>,
    head: GaussianHead,
    v: Vec<Tensor>,
}

impl Snn {
    /// Builds the model (parameters from libtorch's current generator state).
    pub fn new(cfg: PolicyConfig, norm: RunningNorm) -> Result<Self> {
        let ModelConfig::Snn(s) = &cfg.model else { bail!("Snn::new: not an SNN config") };
        let s = s.clone();
        ensure!(!s.widths.is_empty() && s.tau > 0.0, "SNN: at least one layer and tau > 0");
        let core = PolicyCore::new(cfg.clone(), norm);
        let root = core.vs.root();
        let mut layers = Vec::new();
        let mut fan_in = cfg.obs_dim;
        for (i, &w) in s.widths.iter().enumerate() {
            layers.push(Linear::new(&root / "layer" / i, fan_in, w));
            fan_in = w;
        }
        let head = GaussianHead::new(&root / "head", fan_in, cfg.act_dim, cfg.min_std);
        Ok(Snn { core, s, layers, head, v: Vec::new() })
    }
}

impl Policy for Snn {
    fn step(&mut self, obs: &Tensor) -> Gaussian {
        let mut x = self.core.observe(obs, self.layers[0].ws.kind());
        let b = x.size()[0];
        if self.v.len() != self.layers.len() || self.v[0].size()[0] != b {
            self.v = self.s.widths.iter().map(|&w| Tensor::full([b, w as i64], self.s.v_reset, (x.kind(), x.device()))).collect();
        }
        for (l, v) in self.layers.iter().zip(self.v.iter_mut()) {
            let i = l.forward(&x);
            let vm = &*v + (i - (&*v - self.s.v_reset)) / self.s.tau;
            let s = spike(&(&vm - self.s.v_threshold), self.s.surrogate_alpha);
            *v = &s * self.s.v_reset + (1.0 - &s) * &vm;
            x = s;
        }
        let (mean, std) = self.head.forward(&x);
        Gaussian { mean, std }
    }
    fn reset(&mut self) {
        self.v.clear();
    }
    fn reset_where(&mut self, done: &[bool]) {
        for v in self.v.iter_mut() {
            assert_eq!(done.len() as i64, v.size()[0], "reset_where: one flag per environment");
            let d = Tensor::from_slice(done).view([-1, 1]).to_device(v.device());
            *v = v.where_self(&d.logical_not(), &Tensor::full([1], self.s.v_reset, (v.kind(), v.device())));
        }
    }
    fn detach_state(&mut self) {
        self.v = self.v.iter().map(|v| v.detach()).collect();
    }
    fn state(&self) -> Vec<Tensor> {
        self.v.iter().map(|v| v.shallow_clone()).collect()
    }
    fn set_state(&mut self, s: Vec<Tensor>) {
        self.v = s;
    }
    fn initial_state(&self, b: usize) -> Vec<Tensor> {
        let kind = self.layers[0].ws.kind();
        self.s.widths.iter().map(|&w| Tensor::full([b as i64, w as i64], self.s.v_reset, (kind, self.core.device()))).collect()
    }
    fn state_batch_dims(&self) -> Vec<i64> {
        vec![0; self.layers.len()]
    }
    fn to_device(&mut self, device: tch::Device) {
        self.core.to_device(device);
        self.v.clear();
    }
    fn core(&self) -> &PolicyCore {
        &self.core
    }
    fn core_mut(&mut self) -> &mut PolicyCore {
        &mut self.core
    }
}
