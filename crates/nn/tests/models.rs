//! Every model behind the one policy interface: checkpoints reload to identical outputs (also
//! readable from Python's `safetensors`), the SNN's spike and surrogate gradient, state handling.

mod common;
use common::*;
use flypipe_nn::checkpoint;
use flypipe_nn::flygm::Update;
use flypipe_nn::graph::Weights;
use flypipe_nn::models;
use flypipe_nn::policy::{self, Descriptors, Policy, PolicyConfig};
use flypipe_nn::snn::spike;
use std::path::Path;
use tch::{Kind, Tensor};

fn obs_seq(steps: usize, b: usize, seed: i64) -> Vec<Tensor> {
    let _rng = flypipe_nn::policy::global_rng_lock();
    tch::manual_seed(seed);
    (0..steps).map(|_| Tensor::randn([b as i64, OBS as i64], (Kind::Float, tch::Device::Cpu)) * 2.0 + 3.0).collect()
}

fn outputs(p: &mut dyn Policy, obs: &[Tensor]) -> Vec<f32> {
    p.reset();
    let mut v = Vec::new();
    for o in obs {
        let g = p.step(o);
        v.extend(Vec::<f32>::try_from(g.mean.flatten(0, -1)).unwrap());
        v.extend(Vec::<f32>::try_from(g.std.flatten(0, -1)).unwrap());
    }
    v
}

fn configs() -> Vec<(&'static str, PolicyConfig, bool)> {
    vec![
        ("flygm", flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted), true),
        ("flygm_shared_gated", flygm_cfg(Descriptors::PerSuperClass, Update::Gated, Weights::Unweighted), true),
        ("mlp", mlp_cfg(), false),
        ("snn", snn_cfg(), false),
    ]
    .into_iter()
    .chain(gnn_layers().into_iter().map(|(name, l)| (name, gnn_cfg(l), true)))
    .collect()
}

fn graph_for(cfg: &PolicyConfig, needs: bool) -> Option<flypipe_nn::graph::ModelGraph> {
    let w = match &cfg.model {
        policy::ModelConfig::Flygm(g) => g.weights,
        // A GNN reads the edges only, as `checkpoint::Trained` loads its graph.
        policy::ModelConfig::Gnn(_) => Weights::Unweighted,
        _ => Weights::Weighted,
    };
    needs.then(|| graph(40, w))
}

#[test]
fn checkpoints_reload_to_identical_outputs_and_open_in_python() {
    let dir = tempfile::tempdir().unwrap();
    let obs = obs_seq(3, 2, 1);
    for (name, cfg, needs_graph) in configs() {
        let mut p = models::build(&cfg, graph_for(&cfg, needs_graph), 5).unwrap();
        p.obs_norm_mut().update(&Vec::<f32>::try_from(obs[0].flatten(0, -1)).unwrap()).unwrap();
        let want = outputs(p.as_mut(), &obs);
        checkpoint::save(p.as_ref(), dir.path(), name).unwrap();
        let mut q = checkpoint::load(dir.path(), name, graph_for(&cfg, needs_graph)).unwrap();
        assert_eq!(outputs(q.as_mut(), &obs), want, "{name}: reloaded outputs differ");
        assert_eq!(q.config(), &cfg);
        // A freshly built model (another seed) differs, so the comparison above is not vacuous.
        let mut other = models::build(&cfg, graph_for(&cfg, needs_graph), 6).unwrap();
        assert_ne!(outputs(other.as_mut(), &obs), want, "{name}: seed does not matter?");
        // The same file from Python: every tensor with its shape and sum.
        check_python(&dir.path().join(format!("{name}.safetensors")), p.as_ref());
    }
    // A FlyGM checkpoint refuses another graph.
    let cfg = flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted);
    let e = checkpoint::load(dir.path(), "flygm", Some(graph(40, Weights::Unweighted))).err().expect("loaded onto the wrong graph");
    assert!(format!("{e:#}").contains("trained on graph"), "{e:#}");
    drop(cfg);
}

fn check_python(file: &Path, p: &dyn Policy) {
    let py = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    assert!(py.exists(), "{} missing: run scripts/setup.sh (it also provides libtorch)", py.display());
    let script = "import sys, json\nfrom safetensors.numpy import load_file\nd = load_file(sys.argv[1])\nprint(json.dumps({k: [list(v.shape), str(v.dtype), float(v.astype('float64').sum())] for k, v in d.items()}))";
    let out = std::process::Command::new(&py).arg("-c").arg(script).arg(file).output().unwrap();
    assert!(out.status.success(), "python: {}", String::from_utf8_lossy(&out.stderr));
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let tensors = checkpoint::named_tensors(p);
    assert_eq!(got.as_object().unwrap().len(), tensors.len());
    for (k, t) in tensors {
        let e = &got[&k];
        assert_eq!(e[0], serde_json::json!(t.size()), "{k}: shape");
        assert_eq!(e[1], if t.kind() == Kind::Double { "float64" } else { "float32" }, "{k}: dtype");
        let s = t.to_kind(Kind::Double).sum(Kind::Double).double_value(&[]);
        assert!((e[2].as_f64().unwrap() - s).abs() <= 1e-9 * (1.0 + s.abs()), "{k}: python sum {} vs {s}", e[2]);
    }
}

#[test]
fn spike_is_a_step_with_the_atan_surrogate_gradient() {
    let u = Tensor::from_slice(&[-1.0f64, -0.1, 0.0, 0.3, 2.0]).set_requires_grad(true);
    let s = spike(&u, 2.0);
    assert_eq!(Vec::<f64>::try_from(&s.detach()).unwrap(), vec![0.0, 0.0, 1.0, 1.0, 1.0]);
    s.sum(Kind::Double).backward();
    let g = Vec::<f64>::try_from(u.grad()).unwrap();
    for (x, gx) in [-1.0f64, -0.1, 0.0, 0.3, 2.0].iter().zip(g) {
        let want = 1.0 / (1.0 + (std::f64::consts::PI / 2.0 * 2.0 * x).powi(2));
        assert!((gx - want).abs() < 1e-12, "u = {x}: {gx} vs {want}");
    }
}

#[test]
fn recurrent_models_carry_state_and_the_mlp_does_not() {
    let obs = obs_seq(2, 2, 3);
    for (name, cfg, needs_graph) in configs() {
        let mut p = models::build(&cfg, graph_for(&cfg, needs_graph), 5).unwrap();
        let first = p.step(&obs[0]).mean;
        let second = p.step(&obs[0]).mean;
        let carried = (&first - &second).abs().max().double_value(&[]) > 0.0;
        p.reset();
        let again = p.step(&obs[0]).mean;
        assert_eq!((&first - again).abs().max().double_value(&[]), 0.0, "{name}: reset does not restore the initial state");
        if name == "mlp" {
            assert!(!carried && p.state().is_empty(), "mlp: has state");
        } else if name != "snn" {
            // FlyGM's H always moves; an SNN layer may stay silent for one step, so only
            // require that it has state.
            assert!(carried, "{name}: the output does not depend on the carried state");
        }
        if name != "mlp" {
            assert!(!p.state().is_empty(), "{name}: no state");
        }
    }
}
