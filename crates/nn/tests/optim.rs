//! flypipe's AdamW (state in plain tensors) against libtorch's, through tch: the same bits
//! after several updates with weight decay and a learning-rate change; and a save / restore of
//! its state midway continues exactly.

mod common;
use common::*;
use flypipe_nn::flygm::Update;
use flypipe_nn::graph::Weights;
use flypipe_nn::optim::{AdamW, DecayOn};
use flypipe_nn::models;
use flypipe_nn::policy::{self, Descriptors, Policy};
use tch::nn::OptimizerConfig;
use tch::{Kind, Tensor};

fn loss(p: &mut dyn Policy, obs: &Tensor) -> Tensor {
    p.reset();
    let g = p.step(obs);
    (g.mean.square().sum(Kind::Float) + g.std.log().sum(Kind::Float)) * 0.5
}

fn params(p: &dyn Policy) -> Vec<(String, Vec<f32>)> {
    let mut v: Vec<(String, Vec<f32>)> = p.var_store().variables().into_iter().map(|(k, t)| (k, Vec::<f32>::try_from(t.detach().flatten(0, -1)).unwrap())).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

#[test]
fn same_bits_as_libtorch_adamw_and_state_restores_exactly() {
    let cfg = flygm_cfg(Descriptors::PerNeuron, Update::Gated, Weights::Weighted);
    let obs = {
        let _g = policy::global_rng_lock();
        tch::manual_seed(3);
        Tensor::randn([4, OBS as i64], (Kind::Float, tch::Device::Cpu))
    };
    let mut a = models::build(&cfg, Some(graph(40, Weights::Weighted)), 1).unwrap();
    let mut b = models::build(&cfg, Some(graph(40, Weights::Weighted)), 1).unwrap();
    let mut c = models::build(&cfg, Some(graph(40, Weights::Weighted)), 1).unwrap();
    let mut theirs = tch::nn::AdamW { wd: 0.01, ..Default::default() }.build(a.var_store(), 1e-2).unwrap();
    let mut ours = AdamW::new(b.var_store(), 1e-2, 0.01);
    let mut resumed = AdamW::new(c.var_store(), 1e-2, 0.01);
    for step in 0..6 {
        if step == 3 {
            theirs.set_lr(3e-3);
            ours.set_lr(3e-3);
            resumed.set_lr(3e-3);
            // Restore c's optimizer from b's state (as a resumed run does).
            let saved: std::collections::BTreeMap<String, Tensor> = ours.state_tensors("adamw/").into_iter().collect();
            resumed = AdamW::new(c.var_store(), 3e-3, 0.01);
            resumed.load_state("adamw/", &|k| saved.get(k).map(|t| t.shallow_clone())).unwrap();
        }
        theirs.zero_grad();
        loss(a.as_mut(), &obs).backward();
        theirs.step();
        ours.zero_grad();
        loss(b.as_mut(), &obs).backward();
        ours.step().unwrap();
        resumed.zero_grad();
        loss(c.as_mut(), &obs).backward();
        resumed.step().unwrap();
        assert_eq!(params(a.as_ref()), params(b.as_ref()), "step {step}: differs from libtorch's AdamW");
        assert_eq!(params(b.as_ref()), params(c.as_ref()), "step {step}: the restored optimizer differs");
    }
    let fresh = models::build(&cfg, Some(graph(40, Weights::Weighted)), 1).unwrap();
    assert_ne!(params(fresh.as_ref()), params(b.as_ref()), "no update happened");
    // A state with a missing entry is refused.
    let saved: std::collections::BTreeMap<String, Tensor> = ours.state_tensors("adamw/").into_iter().filter(|(k, _)| !k.ends_with("eta")).collect();
    assert!(AdamW::new(c.var_store(), 1e-3, 0.0).load_state("adamw/", &|k| saved.get(k).map(|t| t.shallow_clone())).is_err());
}

/// `DecayOn::Weights` shrinks weight matrices by exactly `1 - lr wd` and leaves biases, norm
/// gains and descriptor tables alone (a step with zero gradients isolates the decay: Adam's
/// own update is then 0); `DecayOn::All` shrinks those too.
#[test]
fn weight_decay_groups_exempt_biases_norms_and_descriptors() {
    let (lr, wd) = (1e-2, 0.5);
    for cfg in [flygm_cfg(Descriptors::PerNeuron, Update::Gated, Weights::Weighted), mlp_cfg()] {
        for on in [DecayOn::Weights, DecayOn::All] {
            let p = models::build(&cfg, matches!(cfg.model, flypipe_nn::policy::ModelConfig::Flygm(_)).then(|| graph(40, Weights::Weighted)), 1).unwrap();
            let before = params(p.as_ref());
            let mut opt = AdamW::with_decay(p.var_store(), lr, wd, on);
            for (_, t) in p.var_store().variables() {
                let mut g = t.grad();
                if !g.defined() {
                    // Gives the variable a (zero) gradient, so the step visits it.
                    (t.sum(Kind::Float) * 0.0).backward();
                    g = t.grad();
                }
                let _ = g.zero_();
            }
            opt.step().unwrap();
            let sizes: std::collections::HashMap<String, Vec<i64>> = p.var_store().variables().into_iter().map(|(k, t)| (k, t.size())).collect();
            let (mut decayed, mut exempt) = (0, 0);
            for ((name, a), (_, b)) in before.iter().zip(params(p.as_ref())) {
                let matrix = sizes[name].len() >= 2 && !name.rsplit('.').next().unwrap().starts_with("eta");
                let shrinks = on == DecayOn::All || matrix;
                for (x, y) in a.iter().zip(&b) {
                    let want = if shrinks { x * (1.0 - (lr * wd) as f32) } else { *x };
                    assert!((y - want).abs() <= 1e-6 * x.abs().max(1.0), "{on:?} {name}: {x} -> {y}, expected {want}");
                }
                if shrinks { decayed += 1 } else { exempt += 1 }
                let name_decays = opt.decays().find(|(n, _)| n == name).map(|(_, d)| d).unwrap();
                assert_eq!(name_decays, if shrinks { wd } else { 0.0 }, "{name}");
            }
            assert!(decayed > 0, "{on:?}: nothing decayed");
            if on == DecayOn::Weights {
                assert!(exempt > 0, "no variable exempt");
                assert!(before.iter().any(|(n, _)| n.ends_with("bias")), "no bias to exempt");
            } else {
                assert_eq!(exempt, 0);
            }
        }
    }
}
