//! The IL loop on TEST DATA (a synthetic tanh teacher): the loss falls for every model, logs are
//! written, and the same run twice gives byte-identical checkpoints.

mod common;
use common::*;
use flypipe_nn::flygm::Update;
use flypipe_nn::graph::Weights;
use flypipe_nn::policy::{self, Descriptors, PolicyConfig};
use flypipe_nn::{checkpoint, il};

fn run(cfg: &PolicyConfig, graph_needed: bool, epochs: usize, lr: f64, seed: u64) -> (il::Report, Vec<u8>, tempfile::TempDir) {
    tch::set_num_threads(1); // tiny models: threads only contend (tests run in parallel)
    let data = teacher_dataset(20, 40, 1);
    let w = match &cfg.model {
        policy::ModelConfig::Flygm(g) => g.weights,
        _ => Weights::Weighted,
    };
    let mut p = policy::build(cfg, graph_needed.then(|| graph(40, w)), seed).unwrap();
    let r = il::train(p.as_mut(), &data, &il_params(epochs, lr), seed, |_| {}).unwrap();
    let dir = tempfile::tempdir().unwrap();
    checkpoint::save(p.as_ref(), dir.path(), "policy").unwrap();
    il::write_logs(dir.path(), &r).unwrap();
    let bytes = std::fs::read(dir.path().join("policy.safetensors")).unwrap();
    (r, bytes, dir)
}

#[test]
fn il_loss_falls_for_every_model() {
    let models: Vec<(&str, PolicyConfig, bool)> = vec![
        ("flygm", flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted), true),
        ("flygm_shared_gated_unweighted", flygm_cfg(Descriptors::PerSuperClass, Update::Gated, Weights::Unweighted), true),
        ("flygm_no_desc", flygm_cfg(Descriptors::None, Update::Replace, Weights::Weighted), true),
        ("mlp", mlp_cfg(), false),
        ("snn", snn_cfg(), false),
    ];
    for (name, cfg, g) in models {
        let t0 = std::time::Instant::now();
        let (r, _, dir) = run(&cfg, g, 12, 1e-2, 0);
        let first = &r.epochs[0].val;
        let last = &r.epochs.last().unwrap().val;
        eprintln!("{name}: val KL {:.3} -> {:.3}, mu MSE {:.3} -> {:.3} (best epoch {}, {:.1} s)", first.kl, last.kl, first.mu_mse, last.mu_mse, r.best_epoch, t0.elapsed().as_secs_f64());
        assert!(last.kl < 0.7 * first.kl, "{name}: validation KL {} -> {} (want -30%)", first.kl, last.kl);
        assert!(last.mu_mse < 0.7 * first.mu_mse, "{name}: validation mu MSE {} -> {} (want -30%)", first.mu_mse, last.mu_mse);
        assert_eq!(r.epochs.len(), 13);
        assert!(r.steps.iter().all(|s| s.grad_norm.is_finite() && s.parts.loss.is_finite()));
        assert!(dir.path().join("il_steps.parquet").is_file() && dir.path().join("il_epochs.parquet").is_file());
    }
}

#[test]
fn same_seed_same_checkpoint_bytes() {
    let cfg = flygm_cfg(Descriptors::PerNeuron, Update::Gated, Weights::Weighted);
    let (_, a, _) = run(&cfg, true, 2, 1e-3, 4);
    let (_, b, _) = run(&cfg, true, 2, 1e-3, 4);
    assert!(a == b, "two identical runs wrote different checkpoints");
    let (_, c, _) = run(&cfg, true, 2, 1e-3, 5);
    assert!(a != c, "the seed does not matter");
    let (_, a, _) = run(&snn_cfg(), false, 2, 1e-3, 4);
    let (_, b, _) = run(&snn_cfg(), false, 2, 1e-3, 4);
    assert!(a == b, "SNN: two identical runs wrote different checkpoints");
}

#[test]
fn logs_open_as_parquet_with_the_figure_columns() {
    let (r, _, dir) = run(&mlp_cfg(), false, 1, 1e-3, 0);
    let py = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.venv/bin/python");
    let script = "import sys, pyarrow.parquet as pq\ns = pq.read_table(sys.argv[1] + '/il_steps.parquet')\ne = pq.read_table(sys.argv[1] + '/il_epochs.parquet')\nprint(s.num_rows, e.num_rows, ','.join(s.column_names), ','.join(e.column_names))";
    let out = std::process::Command::new(&py).arg("-c").arg(script).arg(dir.path()).output().unwrap();
    assert!(out.status.success(), "python: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let f: Vec<&str> = text.split_whitespace().collect();
    assert_eq!(f[0].parse::<usize>().unwrap(), r.steps.len());
    assert_eq!(f[1], "2");
    for c in ["update", "loss", "kl", "mu_mse", "lr", "lambda"] {
        assert!(f[2].split(',').any(|x| x == c), "il_steps lacks {c}");
    }
    for c in ["epoch", "train_loss", "val_loss", "val_mu_mse", "lr"] {
        assert!(f[3].split(',').any(|x| x == c), "il_epochs lacks {c}");
    }
}
