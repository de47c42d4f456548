//! AdamW with its state in plain tensors, so that a training run can save and restore it
//! (libtorch's optimizer, which `tch::nn::AdamW` wraps, keeps its state out of reach). The
//! update itself runs in the C++ shim with exactly the operations of libtorch's
//! `torch::optim::AdamW` (amsgrad off): the same bits as `tch::nn::AdamW` (tested). Weight
//! decay applies to every variable or, as standard practice has it, only to weight matrices
//! ([`DecayOn`]: biases, norm gains and FlyGM's descriptor tables exempt). Also the
//! global gradient-norm clip both training loops apply before a step ([`clip_grad_norm`]).

use crate::shim::from_shim_status;
use anyhow::{ensure, Context, Result};
use std::ffi::c_char;
use tch::nn::VarStore;
use tch::{Kind, Tensor};
use torch_sys::C_tensor;

extern "C" {
    fn flypipe_adamw_step(
        params: *const *mut C_tensor,
        exp_avg: *const *mut C_tensor,
        exp_avg_sq: *const *mut C_tensor,
        steps: *mut i64,
        n: i64,
        lr: f64,
        beta1: f64,
        beta2: f64,
        eps: f64,
        weight_decay: *const f64,
        err: *mut *mut c_char,
    ) -> i32;
    fn flypipe_zero_grad(params: *const *mut C_tensor, n: i64);
}

/// Which variables weight decay shrinks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DecayOn {
    /// Every trainable variable (one parameter group, as `torch.optim.AdamW(model.parameters())`).
    All,
    /// Weight matrices only (variables of two or more dimensions), except descriptor tables
    /// (`eta`, `eta_super_class`: per-neuron embeddings); biases and norm gains are 1-D. The
    /// usual two parameter groups (e.g. minGPT's `configure_optimizers`).
    #[default]
    Weights,
}

impl DecayOn {
    /// Whether the variable `name` of shape `size` is decayed.
    pub fn decays(self, name: &str, size: &[i64]) -> bool {
        match self {
            DecayOn::All => true,
            DecayOn::Weights => {
                let leaf = name.rsplit('.').next().unwrap_or(name);
                size.len() >= 2 && !leaf.starts_with("eta")
            }
        }
    }
}

/// The trainable variables of `vs` with their names, sorted by name (the order AdamW keeps its
/// state in).
pub fn trainable_by_name(vs: &VarStore) -> Vec<(String, Tensor)> {
    let mut named: Vec<(String, Tensor)> = vs.variables().into_iter().filter(|(_, t)| t.requires_grad()).collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    named
}

/// AdamW over the trainable variables of a [`VarStore`] (PyTorch's defaults: betas 0.9 and
/// 0.999, eps 1e-8).
pub struct AdamW {
    lr: f64,
    /// Per variable (0 where exempt).
    weight_decay: Vec<f64>,
    beta1: f64,
    beta2: f64,
    eps: f64,
    names: Vec<String>,
    params: Vec<Tensor>,
    exp_avg: Vec<Tensor>,
    exp_avg_sq: Vec<Tensor>,
    steps: Vec<i64>,
}

impl AdamW {
    /// A fresh optimizer (zero moments, zero steps) for every trainable variable of `vs`,
    /// decaying every one of them.
    pub fn new(vs: &VarStore, lr: f64, weight_decay: f64) -> Self {
        Self::with_decay(vs, lr, weight_decay, DecayOn::All)
    }

    /// As [`AdamW::new`], decaying the variables `on` selects.
    pub fn with_decay(vs: &VarStore, lr: f64, weight_decay: f64, on: DecayOn) -> Self {
        let named = trainable_by_name(vs);
        let zeros = |t: &Tensor| t.zeros_like();
        AdamW {
            lr,
            weight_decay: named.iter().map(|(n, t)| if on.decays(n, &t.size()) { weight_decay } else { 0.0 }).collect(),
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            exp_avg: named.iter().map(|(_, t)| zeros(t)).collect(),
            exp_avg_sq: named.iter().map(|(_, t)| zeros(t)).collect(),
            steps: vec![0; named.len()],
            names: named.iter().map(|(n, _)| n.clone()).collect(),
            params: named.into_iter().map(|(_, t)| t).collect(),
        }
    }

    /// The decay of each variable, by name (0 where exempt).
    pub fn decays(&self) -> impl Iterator<Item = (&str, f64)> {
        self.names.iter().map(String::as_str).zip(self.weight_decay.iter().copied())
    }

    /// Sets the learning rate for the following steps.
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// Drops every gradient (as libtorch's `zero_grad(set_to_none = true)`).
    pub fn zero_grad(&mut self) {
        let p: Vec<*mut C_tensor> = self.params.iter_mut().map(|t| t.as_mut_ptr()).collect();
        // SAFETY: live tensors owned by self for the duration of the call.
        unsafe { flypipe_zero_grad(p.as_ptr(), p.len() as i64) }
    }

    /// One update from the current gradients.
    pub fn step(&mut self) -> Result<()> {
        let ptrs = |v: &mut [Tensor]| v.iter_mut().map(|t| t.as_mut_ptr()).collect::<Vec<_>>();
        let (p, m, v) = (ptrs(&mut self.params), ptrs(&mut self.exp_avg), ptrs(&mut self.exp_avg_sq));
        let mut err: *mut c_char = std::ptr::null_mut();
        // SAFETY: three arrays of live tensors, one of counts and one of decays, all of length n,
        // owned by self.
        let rc = unsafe {
            flypipe_adamw_step(p.as_ptr(), m.as_ptr(), v.as_ptr(), self.steps.as_mut_ptr(), p.len() as i64, self.lr, self.beta1, self.beta2, self.eps, self.weight_decay.as_ptr(), &mut err)
        };
        // SAFETY: rc and err come from that call.
        unsafe { from_shim_status(rc, err, "AdamW step") }
    }

    /// The state as named tensors: `{prefix}exp_avg/{var}`, `{prefix}exp_avg_sq/{var}` and
    /// `{prefix}steps` (`i64`, one per variable in name order).
    pub fn state_tensors(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut v = Vec::with_capacity(2 * self.names.len() + 1);
        for (i, n) in self.names.iter().enumerate() {
            v.push((format!("{prefix}exp_avg/{n}"), self.exp_avg[i].copy()));
            v.push((format!("{prefix}exp_avg_sq/{n}"), self.exp_avg_sq[i].copy()));
        }
        v.push((format!("{prefix}steps"), Tensor::from_slice(&self.steps)));
        v
    }

    /// Restores the state written by [`AdamW::state_tensors`] (every entry must be present
    /// with the variable's shape).
    pub fn load_state(&mut self, prefix: &str, get: &dyn Fn(&str) -> Option<Tensor>) -> Result<()> {
        let steps = get(&format!("{prefix}steps")).context("no AdamW step counts")?;
        let steps = Vec::<i64>::try_from(steps.to_kind(Kind::Int64).flatten(0, -1))?;
        ensure!(steps.len() == self.names.len(), "{} AdamW step counts for {} variables", steps.len(), self.names.len());
        let mut m = Vec::with_capacity(self.names.len());
        let mut v = Vec::with_capacity(self.names.len());
        for (i, n) in self.names.iter().enumerate() {
            for (key, out) in [("exp_avg", &mut m), ("exp_avg_sq", &mut v)] {
                let t = get(&format!("{prefix}{key}/{n}")).with_context(|| format!("no AdamW {key} for {n}"))?;
                ensure!(t.size() == self.params[i].size() && t.kind() == self.params[i].kind(), "AdamW {key} for {n}: shape {:?} {:?}, the variable {:?} {:?}", t.size(), t.kind(), self.params[i].size(), self.params[i].kind());
                out.push(t.to_device(self.params[i].device()).copy());
            }
        }
        self.exp_avg = m;
        self.exp_avg_sq = v;
        self.steps = steps;
        Ok(())
    }
}

/// Clips the global L2 norm of the gradients of `vars` to `max` (PyTorch's
/// `clip_grad_norm_`: every gradient scaled by `max / (norm + 1e-6)` when `norm > max`) and
/// returns the norm before clipping. The squares are summed in `f64`, variable by variable in
/// the given order, so the result is deterministic. Variables without a gradient count as 0.
pub fn clip_grad_norm(vars: &[Tensor], max: f64) -> f64 {
    let mut sq = 0.0;
    for v in vars {
        let g = v.grad();
        if g.defined() {
            sq += g.square().sum(Kind::Double).double_value(&[]);
        }
    }
    let norm = sq.sqrt();
    if norm > max {
        let c = max / (norm + 1e-6);
        tch::no_grad(|| {
            for v in vars {
                let mut g = v.grad();
                if g.defined() {
                    let _ = g.g_mul_scalar_(c);
                }
            }
        });
    }
    norm
}
