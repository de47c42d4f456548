//! Shared test fixtures: a tiny random graph, small model configs, and a small synthetic
//! imitation dataset. All of it is TEST DATA (a known teacher), labelled as such.
#![allow(dead_code)]

use flypipe_connectome::csr::Csr;
use flypipe_connectome::tables::Flow;
use flypipe_dataset::{Dataset, Episode, ObsField, Steps, Summary};
use flypipe_nn::flygm::{FlyGmConfig, Inject, LayerInit, PsiOutput, Update};
use flypipe_nn::graph::{ModelGraph, Weights};
use flypipe_nn::il::{IlParams, Rng};
use flypipe_nn::mlp::MlpConfig;
use flypipe_nn::policy::{Descriptors, ModelConfig, PolicyConfig, Topology};
use flypipe_nn::snn::SnnConfig;

pub const OBS: usize = 6;
pub const ACT: usize = 3;

fn unif(r: &mut Rng) -> f64 {
    (r.next_u64() >> 11) as f64 / (1u64 << 53) as f64
}

/// A random directed graph on `n` neurons (no self loops), signed weights in [-0.5, 0.5];
/// the first `n/5` neurons afferent, the last `n/8` efferent; three super_classes.
pub fn tiny_graph(n: usize, density: f64, seed: u64) -> (Csr, Vec<Flow>, Vec<String>) {
    let mut r = Rng::new(seed);
    let (mut rows, mut cols, mut vals) = (vec![], vec![], vec![]);
    for i in 0..n {
        for j in 0..n {
            if i != j && unif(&mut r) < density {
                rows.push(i as u32);
                cols.push(j as u32);
                vals.push((unif(&mut r) - 0.5) as f32);
            }
        }
    }
    let w = Csr::from_sorted(n, n, &rows, &cols, &vals);
    let flow = (0..n).map(|i| if i < n / 5 { Flow::Afferent } else if i >= n - n / 8 { Flow::Efferent } else { Flow::Intrinsic }).collect();
    let sc = (0..n).map(|i| ["sensory", "central", "motor"][i % 3].to_string()).collect();
    (w, flow, sc)
}

pub fn graph(n: usize, weights: Weights) -> ModelGraph {
    let (w, f, s) = tiny_graph(n, 0.15, 7);
    ModelGraph::from_parts(&w, &f, &s, weights).unwrap()
}

pub fn flygm_cfg(descriptors: Descriptors, update: Update, weights: Weights) -> PolicyConfig {
    PolicyConfig {
        obs_dim: OBS,
        act_dim: ACT,
        norm_clip: 10.0,
        norm_eps: 1e-8,
        min_std: 1e-3,
        model: ModelConfig::Flygm(FlyGmConfig {
            channels: 8,
            rounds: 2,
            enc_dim: 8,
            descriptors,
            descriptor_dim: 2,
            psi_hidden: vec![8],
            psi_output: PsiOutput::Tanh,
            update,
            inject: Inject::Once,
            dec_hidden: vec![16],
            init: LayerInit::He,
            weights,
            topology: Topology::Connectome,
        }),
    }
}

pub fn mlp_cfg() -> PolicyConfig {
    PolicyConfig { model: ModelConfig::Mlp(MlpConfig { hidden: vec![32, 32, 32, 32] }), ..flygm_cfg(Descriptors::None, Update::Replace, Weights::Weighted) }
}

pub fn snn_cfg() -> PolicyConfig {
    PolicyConfig {
        model: ModelConfig::Snn(SnnConfig { widths: vec![16, 32, 32], tau: 2.0, v_threshold: 1.0, v_reset: 0.0, surrogate_alpha: 2.0 }),
        ..flygm_cfg(Descriptors::None, Update::Replace, Weights::Weighted)
    }
}

/// TEST DATA: `episodes` episodes of `len` steps; observations are sinusoids with
/// per-episode phases and an offset/scale that RunningNorm has to learn; the expert is a fixed
/// smooth function of the current observation: mean = tanh(A obs), std = 0.15 + 0.1 sigmoid(B obs).
pub fn teacher_dataset(episodes: usize, len: usize, seed: u64) -> Dataset {
    let mut r = Rng::new(seed);
    let a: Vec<f64> = (0..ACT * OBS).map(|_| unif(&mut r) * 1.2 - 0.6).collect();
    let b: Vec<f64> = (0..ACT * OBS).map(|_| unif(&mut r) * 2.0 - 1.0).collect();
    let mut s = Steps::default();
    let mut eps = Vec::new();
    for e in 0..episodes {
        let ph: Vec<f64> = (0..OBS).map(|_| unif(&mut r) * 6.28).collect();
        for t in 0..len {
            let o: Vec<f64> = (0..OBS).map(|i| 3.0 + 2.0 * ((0.2 + 0.07 * i as f64) * t as f64 + ph[i]).sin()).collect();
            let on: Vec<f64> = o.iter().map(|x| (x - 3.0) / 1.4).collect();
            for k in 0..ACT {
                let za: f64 = (0..OBS).map(|i| a[k * OBS + i] * on[i]).sum();
                let zb: f64 = (0..OBS).map(|i| b[k * OBS + i] * on[i]).sum();
                s.expert_mean.push(za.tanh() as f32);
                s.expert_std.push((0.15 + 0.1 / (1.0 + (-zb).exp())) as f32);
                s.action.push(za.tanh() as f32);
            }
            s.obs.extend(o.iter().map(|&x| x as f32));
            s.episode.push(e as i32);
            s.step.push(t as i32);
            s.reward.push(0.0);
            s.cmd_speed.push(0.0);
            s.cmd_yaw_rate.push(0.0);
            s.start.push("rest".into());
        }
        eps.push(Episode {
            episode: e as i32, seed: e as i64, cmd_speed: 0.0, cmd_yaw_rate: 0.0, start: "rest".into(), length: len as i32,
            success: true, kept: true, drop_reason: String::new(), angle_error_deg: 0.0, position_error_mm: 0.0,
            forward_speed_mm_s: 0.0, yaw_rate_rad_s: 0.0, episode_return: 0.0,
        });
    }
    let summary = Summary {
        obs_dim: OBS,
        act_dim: ACT,
        obs_layout: vec![ObsField { name: "sines".into(), size: OBS, doc: "test data: sinusoids".into() }],
        control_dt: 0.01,
        episodes_run: episodes,
        episodes_kept: episodes,
        dropped: Default::default(),
        steps: episodes * len,
        data_source: "test data: synthetic tanh teacher".into(),
    };
    Dataset { summary, steps: s, episodes: eps }
}

pub fn il_params(epochs: usize, lr: f64) -> IlParams {
    IlParams {
        epochs,
        batch_size: 8,
        seq_len: 8,
        burn_in: 0,
        lr,
        weight_decay: 0.01,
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
    }
}
