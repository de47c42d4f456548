//! FlyGM forward: gradients (finite differences), the weight variants, batching along the
//! channel dimension, state across steps and per-environment resets.

mod common;
use common::*;
use flypipe_nn::flygm::{FlyGm, PsiWeights, Update};
use flypipe_nn::graph::Weights;
use flypipe_nn::models;
use flypipe_nn::policy::{Descriptors, ModelConfig, Policy};
use flypipe_nn::running_norm::RunningNorm;
use tch::{Kind, Tensor};

fn obs_seq(steps: usize, b: usize, seed: i64) -> Vec<Tensor> {
    let _rng = flypipe_nn::policy::global_rng_lock();
    tch::manual_seed(seed);
    (0..steps).map(|_| Tensor::randn([b as i64, OBS as i64], (Kind::Float, tch::Device::Cpu)) * 2.0 + 1.0).collect()
}

/// A scalar of everything the policy outputs over a few steps with state carried.
fn objective(p: &mut dyn Policy, obs: &[Tensor], r1: &Tensor, r2: &Tensor) -> Tensor {
    p.reset();
    let mut acc = Tensor::zeros([], (Kind::Double, tch::Device::Cpu));
    for o in obs {
        let g = p.step(&o.to_kind(Kind::Double));
        acc = acc + (g.mean * r1).sum(Kind::Double) + (g.std.log() * r2).sum(Kind::Double);
    }
    acc
}

fn gradient_check(descriptors: Descriptors, update: Update, psi: PsiWeights) {
    let mut cfg = flygm_cfg(descriptors, update, Weights::Weighted);
    if let ModelConfig::Flygm(g) = &mut cfg.model {
        g.psi_weights = psi;
    }
    let mut m = {
        let _rng = flypipe_nn::policy::global_rng_lock();
        tch::manual_seed(3);
        FlyGm::new(cfg, graph(40, Weights::Weighted), RunningNorm::new(OBS, 1e-8, 10.0)).unwrap()
    };
    m.obs_norm_mut().update(&Vec::<f32>::try_from(obs_seq(4, 8, 9)[0].flatten(0, -1)).unwrap()).unwrap();
    m.to_double();
    let obs = obs_seq(3, 2, 1);
    let (r1, r2) = {
        let _rng = flypipe_nn::policy::global_rng_lock();
        tch::manual_seed(5);
        (Tensor::randn([2, ACT as i64], (Kind::Double, tch::Device::Cpu)), Tensor::randn([2, ACT as i64], (Kind::Double, tch::Device::Cpu)))
    };
    let vars = m.var_store().variables();
    let f = objective(&mut m, &obs, &r1, &r2);
    f.backward();
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    let (mut checked, mut worst, mut largest) = (0, 0.0f64, 0.0f64);
    for name in names {
        let v = &vars[name];
        let g = v.grad();
        assert!(g.defined(), "{name}: no gradient");
        let n = v.numel() as i64;
        // Up to 12 entries per tensor, spread over it.
        let picks: Vec<i64> = (0..n.min(12)).map(|k| k * n / n.min(12)).collect();
        for i in picks {
            let flat = v.view([-1]);
            let orig = flat.double_value(&[i]);
            let eps = 1e-6;
            let at = |x: f64, m: &mut FlyGm| {
                tch::no_grad(|| {
                    let _ = v.view([-1]).get(i).fill_(x);
                });
                tch::no_grad(|| objective(m, &obs, &r1, &r2).double_value(&[]))
            };
            let fp = at(orig + eps, &mut m);
            let fm = at(orig - eps, &mut m);
            at(orig, &mut m);
            let fd = (fp - fm) / (2.0 * eps);
            let an = g.view([-1]).double_value(&[i]);
            let err = (fd - an).abs() / (1e-6 + fd.abs().max(an.abs()));
            assert!(err < 1e-4 || (fd - an).abs() < 1e-8, "{name}[{i}]: finite difference {fd}, autograd {an}");
            worst = worst.max((fd - an).abs());
            largest = largest.max(an.abs());
            checked += 1;
        }
    }
    assert!(checked > 100, "only {checked} entries checked");
    assert!(largest > 1e-2, "all gradients are tiny ({largest}): the check would prove nothing");
    eprintln!("{descriptors:?}/{update:?}: {checked} entries, largest |grad| {largest:.3}, worst |fd - autograd| {worst:.2e}");
}

#[test]
fn gradient_matches_finite_differences_per_neuron_replace() {
    gradient_check(Descriptors::PerNeuron, Update::Replace, PsiWeights::Tied);
}

#[test]
fn gradient_matches_finite_differences_untied_rounds() {
    gradient_check(Descriptors::PerNeuron, Update::Replace, PsiWeights::Untied);
}

#[test]
fn gradient_matches_finite_differences_shared_gated() {
    gradient_check(Descriptors::PerSuperClass, Update::Gated, PsiWeights::Tied);
}

/// Untied rounds hold K copies of `f_psi` (one per round, the rest shared), and with every
/// round's copy set to the tied model's `f_psi` they compute the tied model exactly.
#[test]
fn untied_rounds_with_equal_weights_equal_tied_rounds() {
    let tied_cfg = flygm_cfg(Descriptors::PerNeuron, Update::Gated, Weights::Weighted);
    let mut untied_cfg = tied_cfg.clone();
    let ModelConfig::Flygm(g) = &mut untied_cfg.model else { unreachable!() };
    g.psi_weights = PsiWeights::Untied;
    let rounds = g.rounds;
    let mut tied = models::build(&tied_cfg, Some(graph(40, Weights::Weighted)), 11).unwrap();
    let mut untied = models::build(&untied_cfg, Some(graph(40, Weights::Weighted)), 12).unwrap();
    let tv = tied.var_store().variables();
    let uv = untied.var_store().variables();
    let psi_params: i64 = tv.iter().filter(|(n, _)| n.starts_with("f_psi.")).map(|(_, t)| t.numel() as i64).sum();
    let count = |m: &std::collections::HashMap<String, Tensor>| m.values().map(|t| t.numel() as i64).sum::<i64>();
    assert!(psi_params > 0);
    assert_eq!(count(&uv), count(&tv) + (rounds as i64 - 1) * psi_params, "untied: one f_psi per round");
    let mut differs = false;
    let o = obs_seq(1, 2, 4).remove(0);
    differs |= (tied.step(&o).mean - untied.step(&o).mean).abs().max().double_value(&[]) > 1e-6;
    assert!(differs, "differently initialised models agree: the comparison below would prove nothing");
    tch::no_grad(|| {
        for (name, t) in &uv {
            let src = match name.strip_prefix("f_psi_round") {
                Some(rest) => format!("f_psi{}", &rest[rest.find('.').unwrap()..]),
                None => name.clone(),
            };
            let mut t = t.shallow_clone();
            t.copy_(&tv[&src]);
        }
    });
    tied.reset();
    untied.reset();
    for o in obs_seq(3, 2, 5) {
        let (a, b) = (tied.step(&o), untied.step(&o));
        assert_eq!(Vec::<f32>::try_from(a.mean.flatten(0, -1)).unwrap(), Vec::<f32>::try_from(b.mean.flatten(0, -1)).unwrap());
        assert_eq!(Vec::<f32>::try_from(a.std.flatten(0, -1)).unwrap(), Vec::<f32>::try_from(b.std.flatten(0, -1)).unwrap());
    }
}

#[test]
fn unweighted_equals_weighted_with_unit_weights() {
    let (mut w, f, s) = tiny_graph(40, 0.15, 7);
    let unweighted = flypipe_nn::graph::ModelGraph::from_parts(&w, &f, &s, Weights::Unweighted).unwrap();
    w.values.iter_mut().for_each(|v| *v = 1.0);
    let ones = flypipe_nn::graph::ModelGraph::from_parts(&w, &f, &s, Weights::Weighted).unwrap();
    assert_eq!(unweighted.fingerprint, ones.fingerprint);
    let cfg = flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted);
    let mut a = models::build(&cfg, Some(ones), 11).unwrap();
    let mut b = models::build(&cfg, Some(unweighted), 11).unwrap();
    let (wd, _, _) = tiny_graph(40, 0.15, 7);
    let mut c = models::build(&cfg, Some(flypipe_nn::graph::ModelGraph::from_parts(&wd, &f, &s, Weights::Weighted).unwrap()), 11).unwrap();
    let mut differs = false;
    for o in obs_seq(3, 2, 4) {
        let (ga, gb, gc) = (a.step(&o), b.step(&o), c.step(&o));
        assert_eq!(Vec::<f32>::try_from(ga.mean.flatten(0, -1)).unwrap(), Vec::<f32>::try_from(gb.mean.flatten(0, -1)).unwrap());
        assert_eq!(Vec::<f32>::try_from(ga.std.flatten(0, -1)).unwrap(), Vec::<f32>::try_from(gb.std.flatten(0, -1)).unwrap());
        differs |= (ga.mean - gc.mean).abs().max().double_value(&[]) > 1e-6;
    }
    assert!(differs, "the signed weights made no difference: the test would not catch a weight mix-up");
}

#[test]
fn batched_environments_equal_separate_runs_and_reset_where_clears_one() {
    for d in [Descriptors::PerNeuron, Descriptors::PerSuperClass, Descriptors::None] {
        let cfg = flygm_cfg(d, Update::Gated, Weights::Weighted);
        let mut batched = models::build(&cfg, Some(graph(40, Weights::Weighted)), 2).unwrap();
        let mut single = models::build(&cfg, Some(graph(40, Weights::Weighted)), 2).unwrap();
        let obs = obs_seq(4, 3, 8);
        let outs: Vec<Tensor> = obs.iter().map(|o| batched.step(o).mean).collect();
        for e in 0..3 {
            single.reset();
            for (t, o) in obs.iter().enumerate() {
                let g = single.step(&o.narrow(0, e, 1));
                let diff = (g.mean - outs[t].narrow(0, e, 1)).abs().max().double_value(&[]);
                assert!(diff < 1e-5, "{d:?}: env {e} step {t}: batched and separate differ by {diff}");
            }
        }
        // The state matters (a recurrent model), and reset_where clears exactly env 1.
        let again = batched.step(&obs[0]).mean;
        assert!((&again - &outs[0]).abs().max().double_value(&[]) > 1e-6, "{d:?}: output does not depend on the carried state");
        batched.reset_where(&[false, true, false]);
        let after = batched.step(&obs[0]).mean;
        let fresh_env1 = (after.narrow(0, 1, 1) - outs[0].narrow(0, 1, 1)).abs().max().double_value(&[]);
        assert!(fresh_env1 < 1e-6, "{d:?}: env 1 was not reset ({fresh_env1})");
        assert!((after.narrow(0, 0, 1) - outs[0].narrow(0, 0, 1)).abs().max().double_value(&[]) > 1e-6, "{d:?}: env 0 was reset too");
    }
}

/// Every graph variant scaled by `OperatorScale::SpectralRadius` runs on that radius: checked
/// by power iteration through the model's own sparse product, for weighted and unit weights
/// (whose raw radii differ by an order of magnitude), with and without the in-degree row rule.
#[test]
fn every_graph_is_scaled_to_the_configured_spectral_radius() {
    use flypipe_nn::graph::{ModelGraph, OperatorScale, RowNorm, Weights};
    let (w, f, s) = common::tiny_graph(60, 0.15, 7);
    let mut raw = vec![];
    for (weights, rows) in [(Weights::Weighted, RowNorm::AsStored), (Weights::Unweighted, RowNorm::AsStored), (Weights::Weighted, RowNorm::InDegree), (Weights::Unweighted, RowNorm::InDegree)] {
        let op = OperatorScale::SpectralRadius { target: 0.99, iterations: 300, rows };
        let g = ModelGraph::from_parts_with(&w, &f, &s, weights, &op).unwrap();
        assert!((g.radius_after - 0.99).abs() < 1e-3, "{weights:?}: recorded radius {}", g.radius_after);
        // Independent estimate: ||W^k x|| growth through the product the model uses.
        let mut x = tch::Tensor::ones([60, 1], (tch::Kind::Float, tch::Device::Cpu));
        let mut logs = 0.0;
        for k in 0..400 {
            let y = g.w.matmul(&x).unwrap();
            let ny = y.norm().double_value(&[]);
            if k >= 200 {
                logs += ny.ln();
            }
            x = y / ny;
        }
        let rho = (logs / 200.0).exp();
        assert!((rho - 0.99).abs() < 1e-2, "{weights:?}: the model's W has spectral radius {rho}");
        raw.push(g.radius_before);
        if rows == RowNorm::InDegree {
            // W as the model uses it, read back column by column: row v = stored row v / in-degree(v)
            // times one global factor, the same for every row.
            let dense = g.w.matmul(&tch::Tensor::eye(60, (tch::Kind::Float, tch::Device::Cpu))).unwrap();
            let dense: Vec<f32> = Vec::try_from(dense.flatten(0, -1)).unwrap();
            let mut factors = vec![];
            for r in 0..60 {
                let (a, b) = (w.indptr[r] as usize, w.indptr[r + 1] as usize);
                for (k, &c) in w.indices[a..b].iter().enumerate() {
                    let stored = if weights == Weights::Weighted { w.values[a + k] } else { 1.0 };
                    factors.push((dense[r * 60 + c as usize] * (b - a) as f32 / stored) as f64);
                }
            }
            let (lo, hi) = factors.iter().fold((f64::MAX, f64::MIN), |(l, h), &x| (l.min(x), h.max(x)));
            assert!(lo > 0.0 && (hi - lo) / lo < 1e-4, "{weights:?}: rows not divided by their in-degree ({lo}..{hi})");
        }
        let unscaled = ModelGraph::from_parts(&w, &f, &s, weights).unwrap();
        assert_ne!(unscaled.fingerprint, g.fingerprint, "scaling must change the operator's fingerprint");
    }
    assert!(raw[1] > 5.0 * raw[0], "unit weights should have a much larger raw radius: {raw:?}");
    assert!(raw[3] < raw[1] / 2.0, "dividing rows by their in-degree should shrink the unit-weight radius: {raw:?}");
}
