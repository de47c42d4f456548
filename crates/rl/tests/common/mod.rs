//! Test fixtures: a memory task (TEST ENVIRONMENT, not the fly), a tiny random graph and
//! small model configs.
#![allow(dead_code)]

use anyhow::{ensure, Result};
use flypipe_connectome::csr::Csr;
use flypipe_connectome::tables::Flow;
use flypipe_nn::critic::ValueConfig;
use flypipe_nn::flygm::{FlyGmConfig, Inject, LayerInit, PsiOutput, Update};
use flypipe_nn::graph::{ModelGraph, Weights};
use flypipe_nn::mlp::MlpConfig;
use flypipe_nn::policy::{Descriptors, ModelConfig, PolicyConfig, Topology};
use flypipe_nn::rng::Rng;
use flypipe_nn::schedule::LrSchedule;
use flypipe_rl::env::{EnvCarry, EpisodeEnd, Transition, VecEnvironment};
use flypipe_rl::PpoParams;

/// The memory task (sb3-contrib's CartPole-without-velocity idea, reduced to its core): at an
/// episode's first step the observation shows a cue c in {-1, +1}; afterwards it shows 0. The
/// action should equal c at every later step: reward -(a - c)^2 for t >= 1, 0 at t = 0;
/// episodes end by their time limit after `len` steps (truncation). A feed-forward policy can
/// do no better than a = 0 (reward -1 per step); a recurrent one can reach 0.
///
/// Observation: [cue at t = 0 else 0, 1 at t = 0 else 0, 1].
pub struct MemoryEnv {
    pub n: usize,
    pub len: usize,
    t: Vec<usize>,
    cue: Vec<f32>,
    rng: Rng,
}

pub const MEM_OBS: usize = 3;

impl MemoryEnv {
    pub fn new(n: usize, len: usize, seed: u64) -> Self {
        let mut e = MemoryEnv { n, len, t: vec![0; n], cue: vec![0.0; n], rng: Rng::new(seed) };
        for i in 0..n {
            e.cue[i] = e.draw();
        }
        e
    }
    fn draw(&mut self) -> f32 {
        if self.rng.next_u64() & 1 == 0 { -1.0 } else { 1.0 }
    }
    fn obs_row(&self, i: usize) -> [f32; 3] {
        if self.t[i] == 0 { [self.cue[i], 1.0, 1.0] } else { [0.0, 0.0, 1.0] }
    }
}

impl VecEnvironment for MemoryEnv {
    fn num_envs(&self) -> usize {
        self.n
    }
    fn obs_dim(&self) -> usize {
        MEM_OBS
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn observe(&self) -> Vec<f32> {
        (0..self.n).flat_map(|i| self.obs_row(i)).collect()
    }
    fn step(&mut self, actions: &[f32]) -> Result<Transition> {
        ensure!(actions.len() == self.n, "one action per env");
        let mut tr = Transition {
            obs: vec![],
            reward: vec![0.0; self.n],
            terminated: vec![false; self.n],
            truncated: vec![false; self.n],
            final_obs: vec![None; self.n],
            ended: vec![None; self.n],
            teacher: None,
        };
        for i in 0..self.n {
            let a = actions[i].clamp(-1.0, 1.0);
            if self.t[i] >= 1 {
                tr.reward[i] = -(a - self.cue[i]).powi(2);
            }
            self.t[i] += 1;
            if self.t[i] >= self.len {
                tr.truncated[i] = true;
                tr.final_obs[i] = Some(self.obs_row(i).to_vec());
                tr.ended[i] = Some(EpisodeEnd { length: self.len, success: true, reason: "time_limit".into(), angle_error_deg: f64::NAN });
                self.t[i] = 0;
                self.cue[i] = self.draw();
            }
        }
        tr.obs = self.observe();
        Ok(tr)
    }
    fn carry(&self) -> Result<EnvCarry> {
        Ok(EnvCarry { meta: serde_json::json!({"t": self.t, "rng": format!("{:016x}", self.rng.state())}), data: self.cue.clone() })
    }
    fn restore(&mut self, c: &EnvCarry) -> Result<()> {
        let t: Vec<usize> = serde_json::from_value(c.meta["t"].clone())?;
        ensure!(t.len() == self.n && c.data.len() == self.n, "a carry of {} envs for {}", t.len(), self.n);
        self.t = t;
        self.cue = c.data.clone();
        self.rng = Rng::from_state(u64::from_str_radix(c.meta["rng"].as_str().unwrap_or(""), 16)?);
        Ok(())
    }
}

fn unif(r: &mut Rng) -> f64 {
    (r.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// A random directed graph on `n` neurons, signed weights scaled so the operator's gain stays
/// moderate; the first `n/5` neurons afferent, the last `n/8` efferent.
pub fn graph(n: usize, seed: u64) -> ModelGraph {
    let mut r = Rng::new(seed);
    let (mut rows, mut cols, mut vals) = (vec![], vec![], vec![]);
    for i in 0..n {
        for j in 0..n {
            if i != j && unif(&mut r) < 0.15 {
                rows.push(i as u32);
                cols.push(j as u32);
                vals.push((unif(&mut r) - 0.5) as f32);
            }
        }
    }
    let w = Csr::from_sorted(n, n, &rows, &cols, &vals);
    let flow: Vec<Flow> = (0..n).map(|i| if i < n / 5 { Flow::Afferent } else if i >= n - n / 8 { Flow::Efferent } else { Flow::Intrinsic }).collect();
    let sc: Vec<String> = (0..n).map(|i| ["sensory", "central", "motor"][i % 3].to_string()).collect();
    ModelGraph::from_parts(&w, &flow, &sc, Weights::Weighted).unwrap()
}

pub fn flygm_cfg(obs: usize, act: usize) -> PolicyConfig {
    PolicyConfig {
        obs_dim: obs,
        act_dim: act,
        norm_clip: 10.0,
        norm_eps: 1e-8,
        min_std: 1e-3, blind: vec![],
        model: ModelConfig::Flygm(FlyGmConfig {
            channels: 8,
            rounds: 2,
            enc_dim: 8,
            descriptors: Descriptors::PerNeuron,
            descriptor_dim: 2,
            psi_hidden: vec![8],
            psi_output: PsiOutput::Tanh,
            psi_weights: flypipe_nn::flygm::PsiWeights::Tied,
            update: Update::Gated,
            inject: Inject::Once,
            dec_hidden: vec![16],
            init: LayerInit::He,
            weights: Weights::Weighted,
            topology: Topology::Connectome,
            operator: flypipe_nn::graph::OperatorScale::AsStored,
        }),
    }
}

pub fn mlp_cfg(obs: usize, act: usize) -> PolicyConfig {
    PolicyConfig { model: ModelConfig::Mlp(MlpConfig { hidden: vec![32, 32] }), ..flygm_cfg(obs, act) }
}

pub fn value_cfg() -> ValueConfig {
    ValueConfig { hidden: vec![32, 32], layer_norm: true }
}

/// Small PPO settings for the memory task.
pub fn ppo_params(iterations: usize) -> PpoParams {
    PpoParams {
        num_envs: 16,
        rollout_steps: 16,
        seq_len: 8,
        iterations,
        segment_iterations: 10,
        epochs: 4,
        minibatches: 2,
        gamma: 0.9,
        gae_lambda: 0.95,
        clip: 0.2,
        value_clip: 0.0,
        vf_coef: 0.5,
        ent_coef: 0.0,
        norm_adv: true,
        max_grad_norm: 0.5,
        actor_lr: 3e-3,
        critic_lr: 3e-3,
        weight_decay: 0.0,
        decay_on: flypipe_nn::optim::DecayOn::Weights,
        lr_schedule: LrSchedule::Constant,
        plateau_factor: 0.5,
        plateau_patience: 5,
        plateau_threshold: 1e-4,
        min_lr: 0.0,
        target_kl: 0.0,
        critic_warmup: 0,
        kl_to_il: 0.0,
        norm_reward: false,
        reward_clip: 10.0,
        update_obs_norm: true,
        batch_parts: 1,
    }
}

/// Small IL settings (the IL loop is tested in flypipe-nn; these only size it).
pub fn il_params() -> flypipe_nn::il::IlParams {
    use flypipe_nn::il::*;
    IlParams {
        epochs: 10,
        batch_size: 8,
        seq_len: 8,
        burn_in: 0,
        lr: 1e-3,
        weight_decay: 0.0,
        decay_on: flypipe_nn::optim::DecayOn::Weights,
        grad_clip: 1.0,
        alpha: 1.0,
        lambda0: 10.0,
        lambda_steps: 100.0,
        plateau_factor: 0.5,
        plateau_patience: 5,
        plateau_threshold: 1e-4,
        min_lr: 0.0,
        val_fraction: 0.2,
        split_seed: 0,
        max_sequences_per_epoch: 0,
        max_val_sequences: 0,
        select_by: SelectBy::Kl,
        kl_direction: KlDirection::PolicyExpert,
        balance: Balance::Sum,
        split: SplitRule::Random,
        closed_loop_every: 0,
        order: flypipe_nn::il::WindowOrder::Shuffled,
        ema: 0.0,
        batch_parts: 1,
    }
}
