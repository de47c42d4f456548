//! flypipe's AdamW (state in plain tensors) against libtorch's, through tch: the same bits
//! after several updates with weight decay and a learning-rate change; and a save / restore of
//! its state midway continues exactly.

mod common;
use common::*;
use flypipe_nn::flygm::Update;
use flypipe_nn::graph::Weights;
use flypipe_nn::optim::AdamW;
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
    let mut a = policy::build(&cfg, Some(graph(40, Weights::Weighted)), 1).unwrap();
    let mut b = policy::build(&cfg, Some(graph(40, Weights::Weighted)), 1).unwrap();
    let mut c = policy::build(&cfg, Some(graph(40, Weights::Weighted)), 1).unwrap();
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
    let fresh = policy::build(&cfg, Some(graph(40, Weights::Weighted)), 1).unwrap();
    assert_ne!(params(fresh.as_ref()), params(b.as_ref()), "no update happened");
    // A state with a missing entry is refused.
    let saved: std::collections::BTreeMap<String, Tensor> = ours.state_tensors("adamw/").into_iter().filter(|(k, _)| !k.ends_with("eta")).collect();
    assert!(AdamW::new(c.var_store(), 1e-3, 0.0).load_state("adamw/", &|k| saved.get(k).map(|t| t.shallow_clone())).is_err());
}
