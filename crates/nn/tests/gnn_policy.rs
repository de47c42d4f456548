//! The standard-GNN policies (App. H) as the training loops use them: every parameter receives
//! a gradient through two control steps (the recurrent state included), the names in
//! `VARIANTS`, and a GNN without its graph refused. Checkpoint reloads and state handling are in
//! `models.rs`, with every other model.

mod common;
use common::*;
use flypipe_nn::graph::Weights;
use flypipe_nn::{models, policy};
use flypipe_nn::models::Variant;
use tch::{Kind, Tensor};

#[test]
fn every_parameter_learns_through_two_steps() {
    for (name, layer) in gnn_layers() {
        assert_eq!(Variant::parse(name).unwrap(), Variant::Gnn(layer), "{name}");
        let cfg = gnn_cfg(layer);
        let mut p = models::build(&cfg, Some(graph(40, Weights::Unweighted)), 3).unwrap();
        let obs = {
            let _rng = policy::global_rng_lock();
            tch::manual_seed(11);
            Tensor::randn([2, OBS as i64], (Kind::Float, tch::Device::Cpu))
        };
        p.reset();
        let _ = p.step(&obs);
        let g = p.step(&(&obs * 0.5));
        assert!(bool::try_from(g.mean.isfinite().all()).unwrap() && bool::try_from(g.std.gt(0.0).all()).unwrap(), "{name}: outputs");
        (g.mean.square().sum(Kind::Float) + g.std.sum(Kind::Float)).backward();
        for (var, t) in p.var_store().variables() {
            let grad = t.grad();
            assert!(grad.defined() && grad.abs().sum(Kind::Float).double_value(&[]) > 0.0, "{name}: {var} gets no gradient");
        }
    }
}

#[test]
fn a_gnn_refuses_to_run_without_its_graph() {
    let e = models::build(&gnn_cfg(flypipe_nn::gnn::GnnLayer::Gat), None, 1).err().expect("built without a graph");
    assert!(e.to_string().contains("needs its graph"), "{e}");
}
