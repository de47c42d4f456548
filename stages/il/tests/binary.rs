//! The `il` binary under the stage protocol, on the toy connectome (the real synthetic ->
//! connectome -> controls code, 300 neurons) and a small TEST dataset (a known tanh teacher),
//! with the parameters of the project's `pipeline.yaml` and its toy profile: every model trains and
//! its loss falls, each graph variant runs on its own graph, and the checkpoint is reproducible.

use flypipe_connectome::pipeline::{self, ConnectomeParams, ControlsParams};
use flypipe_connectome::synthetic::{FeatherCompression, Format, SyntheticParams};
use flypipe_dataset::Demonstrations;
use flypipe_nn::graph::{ModelGraph, OperatorScale, Weights};
use flypipe_stage::{Input, Job, JOB_ENV, JOB_FORMAT};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `stages.il.params` of pipeline.yaml with the toy profile's `il.*` overrides merged in, the
/// closed loop off: the TEST dataset has no walking task (no env.json); the closed loop and
/// DAgger are tested on the body in `flypipe-rl` and end to end in the workspace's tests.
fn toy_params() -> BTreeMap<String, Value> {
    let mut p = profile_params("toy");
    p.get_mut("closed_loop").unwrap()["enabled"] = json!(false);
    p.get_mut("dagger").unwrap()["rounds"] = json!(0);
    p.get_mut("train").unwrap()["closed_loop_every"] = json!(0);
    p
}

/// `stages.il.params` of pipeline.yaml with a profile's `il.*` overrides merged in.
fn profile_params(profile: &str) -> BTreeMap<String, Value> {
    // The runner's loader: the profile's overrides and the parameter references resolved.
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../pipeline.yaml");
    let p = flypipe::pipeline::Pipeline::load(&file, Some(profile), &[]).unwrap_or_else(|e| panic!("{profile}: {e}"));
    p.stage("il").expect("the il stage").params.iter().map(|(k, v)| (k.clone(), v.to_json())).collect()
}

/// TEST DATA: 12 episodes of 48 steps, sinusoidal observations, expert mean = tanh(A obs).
fn teacher(dir: &Path) {
    let (od, ad, eps, len) = (6usize, 3usize, 12usize, 48usize);
    let spec = Demonstrations { obs_dim: od, act_dim: ad, episodes: eps, len, start: "walking", control_dt: 0.002, data_source: "test teacher", obs_doc: "test data", heldout: 3 };
    let data = spec.build(|e, t| {
        let o: Vec<f32> = (0..od).map(|i| 2.0 + ((0.15 + 0.05 * i as f32) * t as f32 + e as f32 * 0.7 + i as f32).sin()).collect();
        let mean: Vec<f32> = (0..ad).map(|k| (0..od).map(|i| ((k * od + i) as f32 * 0.37).sin() * (o[i] - 2.0)).sum::<f32>().tanh()).collect();
        (o, mean, vec![0.2; ad])
    });
    data.write(dir).unwrap();
}

struct Fixture {
    _tmp: tempfile::TempDir,
    root: PathBuf,
}

fn fixture() -> Fixture {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().to_path_buf();
    let p = SyntheticParams { neurons: 300, mean_degree: 25.0, seed: 0, formats: vec![Format::Feather], feather_compression: FeatherCompression::Zstd };
    pipeline::synthetic_stage(&root.join("synthetic"), &p).unwrap();
    pipeline::connectome_stage(&root.join("synthetic"), &root.join("connectome"), &ConnectomeParams::default()).unwrap();
    pipeline::controls_stage(&root.join("connectome"), &root.join("controls"), &ControlsParams::default()).unwrap();
    std::fs::create_dir_all(root.join("rollouts")).unwrap();
    teacher(&root.join("rollouts"));
    Fixture { _tmp: tmp, root }
}

fn run(fx: &Fixture, model: &str, seed: u64, threads: usize, tag: &str) -> (PathBuf, Value) {
    let (o, run_dir, out) = start(fx, model, seed, threads, tag, toy_params());
    assert!(o.status.success(), "il[{model}] failed:\n{}", String::from_utf8_lossy(&o.stderr));
    let m: Value = serde_json::from_str(&std::fs::read_to_string(run_dir.join("metrics.json")).unwrap()).unwrap();
    (out, m)
}

fn start(fx: &Fixture, model: &str, seed: u64, threads: usize, tag: &str, params: BTreeMap<String, Value>) -> (std::process::Output, PathBuf, PathBuf) {
    start_env(fx, model, seed, threads, tag, params, &[])
}

/// [`start`] with extra environment variables for the stage process.
fn start_env(fx: &Fixture, model: &str, seed: u64, threads: usize, tag: &str, params: BTreeMap<String, Value>, env: &[(&str, &str)]) -> (std::process::Output, PathBuf, PathBuf) {
    let run_dir = fx.root.join(format!("run-{model}-{seed}-{tag}"));
    let out = run_dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let input = |s: &str| (s.to_string(), vec![Input { instance: s.into(), matrix: BTreeMap::new(), dir: fx.root.join(s), hash: "h".into() }]);
    let job = Job {
        format: JOB_FORMAT,
        stage: "il".into(),
        instance: format!("il[model={model},seed={seed}]"),
        profile: "toy".into(),
        matrix: [("model".to_string(), json!(model)), ("seed".to_string(), json!(seed))].into(),
        params,
        inputs: [input("connectome"), input("controls"), input("rollouts")].into(),
        out_dir: out.clone(),
        metrics_path: run_dir.join("metrics.json"),
        scratch_dir: run_dir.join("scratch"),
        project_dir: fx.root.clone(),
        env: BTreeMap::new(),
        threads,
    };
    let jp = run_dir.join("job.json");
    std::fs::write(&jp, serde_json::to_string(&job).unwrap()).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_il")).env(JOB_ENV, &jp).envs(env.iter().copied()).output().unwrap();
    (o, run_dir, out)
}

#[test]
fn every_profile_gives_parameters_the_stage_accepts_and_unknown_models_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let fx = Fixture { root: tmp.path().to_path_buf(), _tmp: tmp };
    for profile in ["toy", "demo", "paper"] {
        // No inputs exist here: getting as far as reading the dataset means the parameters parsed.
        // The paper profile asks for CUDA: where libtorch sees none, the parsed `device` stops it
        // first, with the error that names the parameter.
        let (o, _, _) = start(&fx, "flygm", 0, 1, profile, profile_params(profile));
        let err = String::from_utf8_lossy(&o.stderr);
        let parsed = err.contains("reading the expert dataset") || (profile == "paper" && !tch::Cuda::is_available() && err.contains("il.params.device: device cuda:0"));
        assert!(!o.status.success() && parsed, "{profile}: {err}");
    }
    let (o, _, _) = start(&fx, "flygm_typo", 0, 1, "typo", toy_params());
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown model `flygm_typo`"));
}

#[test]
fn every_model_trains_on_its_graph_and_checkpoints_reproduce() {
    let fx = fixture();
    // Two instances at a time (separate processes, one libtorch thread each), as `-j 2` would.
    let models = ["flygm", "flygm_shared_desc_unweighted", "rewired", "erdos_renyi", "mlp", "snn", "gcn", "pna"];
    let results: Vec<(PathBuf, Value)> = models
        .chunks(2)
        .flat_map(|pair| {
            std::thread::scope(|s| {
                let hs: Vec<_> = pair.iter().map(|m| s.spawn(|| run(&fx, m, 0, 1, "a"))).collect();
                hs.into_iter().map(|h| h.join().unwrap()).collect::<Vec<_>>()
            })
        })
        .collect();
    let mut prints = BTreeMap::new();
    for (model, (out, m)) in models.iter().copied().zip(&results) {
        for f in ["policy.safetensors", "policy.json", "il_steps.parquet", "il_epochs.parquet", "il.json"] {
            assert!(out.join(f).is_file(), "{model}: no {f}");
        }
        // ~60 updates: lambda(step) is still large, so the MSE part is what the loss drives down
        // (KL falls once lambda reaches 0 after 100 updates; flypipe-nn's IL test checks that).
        let (e0, eb) = (m["val_mse_initial"].as_f64().unwrap(), m["val_mse_best"].as_f64().unwrap());
        assert!(eb < 0.85 * e0, "{model}: validation mu + log-sigma MSE {e0} -> {eb} (want -15%; the SNN is the slowest, ~-20%)");
        // The held-out fit per command and start: groups covering every held-out window once.
        let info: Value = serde_json::from_str(&std::fs::read_to_string(out.join("il.json")).unwrap()).unwrap();
        let groups = info["fit_r2_by_command"].as_array().unwrap_or_else(|| panic!("{model}: no fit_r2_by_command"));
        assert!(!groups.is_empty(), "{model}: fit_r2_by_command is empty");
        let steps: u64 = groups.iter().map(|g| g["steps"].as_u64().unwrap()).sum();
        let seq_len = info["train"]["seq_len"].as_u64().unwrap();
        assert_eq!(steps, info["val_windows"].as_u64().unwrap() * seq_len, "{model}: the groups do not cover the held-out windows");
        for g in groups {
            assert!(g["episodes"].as_u64().unwrap() >= 1 && g["r2"]["action"].as_f64().is_some_and(f64::is_finite), "{model}: {g}");
            assert!(g["rmse"]["action"].as_f64().is_some_and(|e| e.is_finite() && e > 0.0), "{model}: {g}");
        }
        assert!(info["fit_rmse"]["action"].as_f64().is_some_and(|e| e.is_finite() && e > 0.0), "{model}: fit_rmse {}", info["fit_rmse"]);
        let ds = m["data_source"].as_str().unwrap();
        let cfg: Value = serde_json::from_str(&std::fs::read_to_string(out.join("policy.json")).unwrap()).unwrap();
        if model == "mlp" || model == "snn" {
            assert_eq!(ds, "test teacher (no connectome)");
            assert!(cfg["graph_fingerprint"].is_null());
            continue;
        }
        assert!(ds.starts_with("synthetic connectome") && ds.ends_with("; test teacher"), "{model}: data_source {ds}");
        if model == "gcn" || model == "pna" {
            // A standard GNN (App. H) runs on the connectome's edges, unit weights, unscaled.
            let want = ModelGraph::read_with(&fx.root.join("connectome"), Weights::Unweighted, &OperatorScale::AsStored).unwrap().fingerprint;
            assert_eq!(cfg["graph_fingerprint"], json!(want), "{model}: trained on the wrong graph");
            let info: Value = serde_json::from_str(&std::fs::read_to_string(out.join("il.json")).unwrap()).unwrap();
            assert!(info["graph"]["estimated_backward_bytes"].as_u64().unwrap() > 0, "{model}: no memory estimate");
            continue;
        }
        let (dir, w) = match model {
            "rewired" => (fx.root.join("controls/rewired"), Weights::Unweighted),
            "erdos_renyi" => (fx.root.join("controls/erdos_renyi"), Weights::Unweighted),
            "flygm_shared_desc_unweighted" => (fx.root.join("connectome"), Weights::Unweighted),
            _ => (fx.root.join("connectome"), Weights::Weighted),
        };
        // Every graph is scaled by the same rule (pipeline.yaml il.flygm.operator): the model runs
        // on the configured spectral radius whatever its raw gain.
        let op: OperatorScale = serde_json::from_value(toy_params()["flygm"]["operator"].clone()).unwrap();
        let OperatorScale::SpectralRadius { target, .. } = op else { panic!("pipeline.yaml: il.flygm.operator is not spectral_radius") };
        let want = ModelGraph::read_with(&dir, w, &op).unwrap().fingerprint;
        assert_eq!(cfg["graph_fingerprint"], json!(want), "{model}: trained on the wrong graph");
        let info: Value = serde_json::from_str(&std::fs::read_to_string(out.join("il.json")).unwrap()).unwrap();
        let after = info["graph"]["radius_after"].as_f64().unwrap();
        assert!((after - target).abs() < 1e-3 * target, "{model}: spectral radius {after}, configured {target}");
        assert!(info["graph"]["radius_before"].as_f64().unwrap() > 0.0);
        prints.insert(model, want);
    }
    let distinct: std::collections::BTreeSet<&String> = prints.values().collect();
    assert_eq!(distinct.len(), 4, "connectome (weighted, unweighted), rewired and ER graphs must all differ: {prints:?}");

    // Same seed, same bytes: FlyGM twice; the MLP (dense products, whose reduction order
    // depends on libtorch's thread count) with job.threads = 2, which the stage must ignore in
    // favour of its `torch_threads` parameter; another seed differs.
    let bytes = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
    let ((b, _), (c, _), (d, _)) = std::thread::scope(|s| {
        let hb = s.spawn(|| run(&fx, "flygm", 0, 1, "b"));
        let hc = s.spawn(|| run(&fx, "flygm", 1, 1, "c"));
        let hd = s.spawn(|| run(&fx, "mlp", 0, 2, "d"));
        (hb.join().unwrap(), hc.join().unwrap(), hd.join().unwrap())
    });
    let first = &results[0].0;
    assert!(bytes(&b, "policy.safetensors") == bytes(first, "policy.safetensors"), "flygm: the same run twice gave different checkpoints");
    assert!(bytes(&b, "il_epochs.parquet") == bytes(first, "il_epochs.parquet"), "flygm: the same run twice gave different logs");
    assert!(bytes(&c, "policy.safetensors") != bytes(first, "policy.safetensors"), "flygm: the seed does not matter");
    assert!(bytes(&d, "policy.safetensors") == bytes(&results[4].0, "policy.safetensors"), "mlp: job.threads changed the checkpoint");
}

#[test]
fn a_killed_instance_resumes_from_its_scratch_folder_to_the_same_bytes() {
    let fx = fixture();
    let outputs = ["policy.safetensors", "policy.json", "il_steps.parquet", "il_epochs.parquet", "il.json"];
    let (want, m) = run(&fx, "flygm", 0, 1, "whole");
    assert!(m["resumed_from_epoch"].is_null());
    let bytes = |d: &Path| outputs.iter().map(|f| std::fs::read(d.join(f)).unwrap()).collect::<Vec<_>>();
    let stop = [("FLYPIPE_IL_STOP_AFTER_EPOCH", "3")];
    // Killed after epoch 3 (the stage exits non-zero, as a killed run ends), then rerun by the
    // runner: same job file, same scratch folder, a fresh output folder.
    let (o, _, out) = start_env(&fx, "flygm", 0, 1, "killed", toy_params(), &stop);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("stopped after epoch 3"), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(&out).unwrap();
    let (o, run_dir, out) = start(&fx, "flygm", 0, 1, "killed", toy_params());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.contains("resuming after epoch 3"), "{err}");
    assert!(!err.contains("epoch   2"), "epochs 1-3 were trained again:\n{err}");
    let m: Value = serde_json::from_str(&std::fs::read_to_string(run_dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["resumed_from_epoch"], json!(3));
    assert!(bytes(&out) == bytes(&want), "the resumed instance's outputs differ from the uninterrupted one's");

    // A damaged snapshot is ignored with a log line; the rerun starts over, same bytes.
    let (o, run_dir, out) = start_env(&fx, "flygm", 0, 1, "damaged", toy_params(), &stop);
    assert!(!o.status.success());
    // One snapshot folder per DAgger round; round 0 is the initial training.
    let scratch = run_dir.join("scratch").join("round0");
    let f = std::fs::read_dir(&scratch).unwrap().map(|e| e.unwrap().path()).find(|p| p.extension().is_some_and(|e| e == "safetensors")).unwrap();
    let mut b = std::fs::read(&f).unwrap();
    let at = b.len() / 2;
    b[at] ^= 1;
    std::fs::write(&f, b).unwrap();
    std::fs::remove_dir_all(&out).unwrap();
    let (o, _, out) = start(&fx, "flygm", 0, 1, "damaged", toy_params());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.contains("ignoring the resume snapshot") && err.contains("damaged"), "{err}");
    assert!(bytes(&out) == bytes(&want), "the rerun after a damaged snapshot differs from the uninterrupted one");

    // A snapshot of another configuration (same scratch folder, another learning rate) is
    // ignored: a stale folder can never leak into a different run.
    let mut other = toy_params();
    other.get_mut("train").unwrap()["lr"] = json!(1.0e-3);
    let (o, _, out) = start_env(&fx, "flygm", 0, 1, "damaged", other.clone(), &stop);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("ignoring the resume snapshot"));
    std::fs::remove_dir_all(&out).unwrap();
    let (o, _, _) = start(&fx, "flygm", 0, 1, "damaged", toy_params());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.contains("another run or configuration"), "{err}");
}
