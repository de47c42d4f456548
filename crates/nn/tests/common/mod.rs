//! Shared test fixtures: a tiny random graph, small model configs, and a small synthetic
//! imitation dataset. All of it is TEST DATA (a known teacher), labelled as such.
#![allow(dead_code)]

use flypipe_connectome::csr::Csr;
use flypipe_connectome::tables::Flow;
use flypipe_dataset::{Dataset, Demonstrations};
use flypipe_nn::flygm::{FlyGmConfig, Inject, LayerInit, PsiOutput, Update};
use flypipe_nn::graph::{ModelGraph, Weights};
use flypipe_nn::il::{self, IlParams, KlDirection, Rng, SelectBy};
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
        min_std: 1e-3, blind: vec![],
        model: ModelConfig::Flygm(FlyGmConfig {
            channels: 8,
            rounds: 2,
            enc_dim: 8,
            descriptors,
            descriptor_dim: 2,
            psi_hidden: vec![8],
            psi_output: PsiOutput::Tanh,
            psi_weights: flypipe_nn::flygm::PsiWeights::Tied,
            update,
            inject: Inject::Once,
            dec_hidden: vec![16],
            init: LayerInit::He,
            weights,
            topology: Topology::Connectome,
            operator: flypipe_nn::graph::OperatorScale::AsStored,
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

/// A standard-GNN config (App. H) of `layer`, small.
pub fn gnn_cfg(layer: flypipe_nn::gnn::GnnLayer) -> PolicyConfig {
    PolicyConfig {
        model: ModelConfig::Gnn(flypipe_nn::gnn::GnnConfig { layer, dim: 4, depth: 2, enc_dim: 8, dec_hidden: vec![16], topology: Topology::Connectome }),
        ..flygm_cfg(Descriptors::None, Update::Replace, Weights::Weighted)
    }
}

/// Every standard GNN layer with its variant name.
pub fn gnn_layers() -> [(&'static str, flypipe_nn::gnn::GnnLayer); 5] {
    use flypipe_nn::gnn::GnnLayer::*;
    [("gcn", Gcn), ("edgecnn", Edgeconv), ("gat", Gat), ("sage", Sage), ("pna", Pna)]
}

/// TEST DATA: `episodes` episodes of `len` steps; observations are sinusoids with
/// per-episode phases and an offset/scale that RunningNorm has to learn; the expert is a fixed
/// smooth function of the current observation: mean = tanh(A obs), std = 0.15 + 0.1 sigmoid(B obs).
pub fn teacher_dataset(episodes: usize, len: usize, seed: u64) -> Dataset {
    let mut r = Rng::new(seed);
    let a: Vec<f64> = (0..ACT * OBS).map(|_| unif(&mut r) * 1.2 - 0.6).collect();
    let b: Vec<f64> = (0..ACT * OBS).map(|_| unif(&mut r) * 2.0 - 1.0).collect();
    let mut ph: Vec<f64> = Vec::new();
    let spec = Demonstrations {
        obs_dim: OBS, act_dim: ACT, episodes, len, start: "rest", control_dt: 0.01,
        data_source: "test data: synthetic tanh teacher", obs_doc: "test data: sinusoids", heldout: 0,
    };
    spec.build(|_, t| {
        if t == 0 {
            ph = (0..OBS).map(|_| unif(&mut r) * 6.28).collect();
        }
        let o: Vec<f64> = (0..OBS).map(|i| 3.0 + 2.0 * ((0.2 + 0.07 * i as f64) * t as f64 + ph[i]).sin()).collect();
        let on: Vec<f64> = o.iter().map(|x| (x - 3.0) / 1.4).collect();
        let (mut mean, mut std) = (Vec::with_capacity(ACT), Vec::with_capacity(ACT));
        for k in 0..ACT {
            let za: f64 = (0..OBS).map(|i| a[k * OBS + i] * on[i]).sum();
            let zb: f64 = (0..OBS).map(|i| b[k * OBS + i] * on[i]).sum();
            mean.push(za.tanh() as f32);
            std.push((0.15 + 0.1 / (1.0 + (-zb).exp())) as f32);
        }
        (o.iter().map(|&x| x as f32).collect(), mean, std)
    })
}

pub fn il_params(epochs: usize, lr: f64) -> IlParams {
    IlParams {
        epochs,
        batch_size: 8,
        seq_len: 8,
        burn_in: 0,
        lr,
        weight_decay: 0.01,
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
        balance: il::Balance::Sum,
        split: il::SplitRule::Random,
        closed_loop_every: 0,
        order: il::WindowOrder::Shuffled,
        ema: 0.0,
        batch_parts: 1,
    }
}
