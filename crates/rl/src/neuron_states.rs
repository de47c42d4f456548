//! The neurons' states over one closed-loop episode, for the representation analysis of the
//! paper's App. E (Figs. 6-7): after every control step, a graph model's recurrent state `H`
//! (`[N, 1, C]` for the one environment) is appended, giving `T x N x C`. Stored as
//! `neuron_states.safetensors` (one F16 tensor `states` `[T, N, C]`: half the bytes of F32, and
//! the analysis keeps one principal component of it) with the episode's facts beside it in JSON.

use crate::evaluation::Planned;
use anyhow::{ensure, Context, Result};
use flypipe_nn::Policy;
use flypipe_sim::vec_env::AutoReset;
use flypipe_sim::world::World;
use std::path::Path;
use tch::{Kind, Tensor};

/// `T x N x C` states of one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct NeuronStates {
    /// Control steps recorded (shorter than asked if the fly fell).
    pub steps: usize,
    /// Neurons.
    pub neurons: usize,
    /// Channels per neuron.
    pub channels: usize,
    /// Row-major `[t][n][c]`.
    pub values: Vec<f32>,
}

/// Runs `policy` (deterministic mean action) for the one episode `planned`, at most `max_steps`
/// control steps, and records its state after each step. `None` for a model whose state is not
/// one `[N, B, C]` tensor (the MLP has none, the SNN one tensor per layer).
pub fn record(world: &World, policy: &mut dyn Policy, planned: &Planned, max_steps: usize, threads: usize) -> Result<Option<NeuronStates>> {
    if policy.state_batch_dims() != [1] {
        return Ok(None);
    }
    let mut env = world.env(1, threads, AutoReset::Off)?;
    env.reset(0, planned.task.clone(), planned.seed)?;
    policy.reset();
    let (od, mut values, mut shape) = (env.obs_dim(), Vec::new(), None);
    let mut steps = 0usize;
    while env.active(0) && steps < max_steps {
        let obs = Tensor::from_slice(&env.observe_all()).view([1, od as i64]);
        let g = tch::no_grad(|| policy.step(&obs));
        let state = policy.state();
        ensure!(state.len() == 1 && state[0].dim() == 3, "a graph model's state is one [N, B, C] tensor, got {} tensors", state.len());
        let h = state[0].select(1, 0).to_kind(Kind::Float).contiguous();
        let (n, c) = (h.size()[0] as usize, h.size()[1] as usize);
        ensure!(shape.is_none_or(|s| s == (n, c)), "the state changed shape during the episode");
        shape = Some((n, c));
        values.extend(Vec::<f32>::try_from(h.flatten(0, -1))?);
        env.step(&Vec::<f32>::try_from(g.mean.flatten(0, -1))?)?;
        steps += 1;
    }
    let (neurons, channels) = shape.context("the episode ran no step")?;
    Ok(Some(NeuronStates { steps, neurons, channels, values }))
}

impl NeuronStates {
    /// Writes `path` (safetensors, one F16 tensor `states` `[T, N, C]`).
    pub fn write(&self, path: &Path) -> Result<()> {
        let t = Tensor::from_slice(&self.values).view([self.steps as i64, self.neurons as i64, self.channels as i64]).to_kind(Kind::Half);
        Tensor::write_safetensors(&[("states", t)], path).with_context(|| format!("writing {}", path.display()))
    }
}
