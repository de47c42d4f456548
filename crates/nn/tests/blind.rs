//! A model blind to part of the observation (`PolicyConfig::blind`, the `flygm_no_vision`
//! ablation): its outputs do not depend on the blind values at all, while the same model
//! without the blind range does; a range outside the observation is refused.

mod common;
use common::*;
use flypipe_nn::flygm::Update;
use flypipe_nn::graph::Weights;
use flypipe_nn::policy::{Descriptors, PolicyConfig};
use flypipe_nn::models::{self, Variant};
use tch::Tensor;

fn means(cfg: &PolicyConfig, obs: &[Tensor]) -> Vec<Vec<f32>> {
    let mut p = models::build(cfg, Some(graph(40, Weights::Weighted)), 3).unwrap();
    p.reset();
    obs.iter().map(|o| Vec::<f32>::try_from(p.step(o).mean.flatten(0, -1)).unwrap()).collect()
}

#[test]
fn blind_values_change_nothing() {
    let base = flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted);
    let blind = PolicyConfig { blind: vec![[OBS - 2, OBS]], ..base.clone() };
    // Three steps (the state carries), then the same with the last two values replaced.
    let a: Vec<Tensor> = (0..3).map(|t| Tensor::from_slice(&[0.3f32, -0.2, 0.5, 0.1 * t as f32, 0.9, -0.7]).reshape([1, OBS as i64])).collect();
    let b: Vec<Tensor> = a.iter().map(|o| o.copy().index_fill(1, &Tensor::from_slice(&[4i64, 5]), 3.0)).collect();
    assert_eq!(means(&blind, &a), means(&blind, &b), "the blind model saw the blind values");
    assert_ne!(means(&base, &a), means(&base, &b), "the test cannot fail: the values matter to a seeing model");
    // The same parameters either way: blindness is in the input, not the architecture.
    let n = |c: &PolicyConfig| models::build(c, Some(graph(40, Weights::Weighted)), 3).unwrap().var_store().trainable_variables().len();
    assert_eq!(n(&blind), n(&base));
    // The blind range travels with the config (checkpoints) and an old config reads as seeing.
    let json = serde_json::to_string(&blind).unwrap();
    assert_eq!(serde_json::from_str::<PolicyConfig>(&json).unwrap(), blind);
    assert!(!serde_json::to_string(&base).unwrap().contains("blind"));
    for bad in [[OBS - 1, OBS + 1], [2, 2]] {
        let cfg = PolicyConfig { blind: vec![bad], ..base.clone() };
        assert!(models::build(&cfg, Some(graph(40, Weights::Weighted)), 3).is_err(), "{bad:?} accepted");
    }
    assert!(matches!(Variant::parse("flygm_no_vision").unwrap(), Variant::Graph { vision: false, .. }));
    assert!(matches!(Variant::parse("flygm").unwrap(), Variant::Graph { vision: true, .. }));
}
