//! The pieces the PPO stage builds on: the Gaussian's log-density, entropy and seeded sampling;
//! explicit cleared states and selecting / joining recurrent states by environment (replaying
//! stored sequences); done-masking; the value network; gradient clipping; the resume snapshot
//! files; the Parquet log writer.

mod common;
use common::*;
use flypipe_nn::critic::{ValueConfig, ValueNet};
use flypipe_nn::flygm::Update;
use flypipe_nn::graph::Weights;
use flypipe_nn::optim::{clip_grad_norm, AdamW};
use flypipe_nn::models;
use flypipe_nn::policy::{self, Descriptors, Gaussian, Policy, PolicyConfig};
use flypipe_nn::rng::Rng;
use flypipe_nn::{logs, snapshot, state};
use serde_json::json;
use tch::{Kind, Tensor};

fn t2(v: &[f64], cols: i64, kind: Kind) -> Tensor {
    Tensor::from_slice(v).view([-1, cols]).to_kind(kind)
}

fn f64s(t: &Tensor) -> Vec<f64> {
    Vec::<f64>::try_from(t.to_kind(Kind::Double).flatten(0, -1)).unwrap()
}

#[test]
fn gaussian_log_prob_and_entropy_match_the_closed_form() {
    // Hand-computed: a standard normal in one dimension at 0 has log-density -ln(2 pi)/2 and
    // entropy (1 + ln(2 pi))/2.
    let g = Gaussian { mean: t2(&[0.0], 1, Kind::Double), std: t2(&[1.0], 1, Kind::Double) };
    assert!((f64s(&g.log_prob(&t2(&[0.0], 1, Kind::Double)))[0] - -0.918_938_533_204_672_7).abs() < 1e-15);
    assert!((f64s(&g.entropy())[0] - 1.418_938_533_204_672_7).abs() < 1e-15);
    // N(1, 2^2) at 3 (z = 1): -1/2 - ln 2 - ln(2 pi)/2 = -2.112085713764618; entropy 1.4189... + ln 2 = 2.112085713764618.
    let g = Gaussian { mean: t2(&[1.0], 1, Kind::Double), std: t2(&[2.0], 1, Kind::Double) };
    assert!((f64s(&g.log_prob(&t2(&[3.0], 1, Kind::Double)))[0] - -2.112_085_713_764_618).abs() < 1e-14);
    assert!((f64s(&g.entropy())[0] - 2.112_085_713_764_618).abs() < 1e-14);

    // Several dimensions and a batch of two, summed over the dimensions, in f32 and f64.
    let mean: [f64; 6] = [0.1, -0.5, 2.0, 0.0, 0.0, 0.3];
    let std: [f64; 6] = [0.5, 1.0, 2.0, 1.0, 0.3, 0.05];
    let a: [f64; 6] = [0.4, -0.5, -1.0, 1.0, 0.1, 0.31];
    let mut want_lp = [0.0f64; 2];
    let mut want_h = [0.0f64; 2];
    for i in 0..6 {
        let z = (a[i] - mean[i]) / std[i];
        want_lp[i / 3] += -0.5 * z * z - std[i].ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
        want_h[i / 3] += 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln() + std[i].ln();
    }
    for (kind, tol) in [(Kind::Double, 1e-12), (Kind::Float, 1e-4)] {
        let g = Gaussian { mean: t2(&mean, 3, kind), std: t2(&std, 3, kind) };
        let lp = g.log_prob(&t2(&a, 3, kind));
        let h = g.entropy();
        assert_eq!((lp.size(), lp.kind(), h.size(), h.kind()), (vec![2], kind, vec![2], kind));
        for (got, want) in f64s(&lp).iter().zip(want_lp).chain(f64s(&h).iter().zip(want_h)) {
            assert!((got - want).abs() < tol * want.abs().max(1.0), "{kind:?}: {got} vs {want}");
        }
    }
    // The log-density is differentiable in the mean: d/d mu log p = (a - mu) / sigma^2.
    let mu = t2(&[0.2, -0.1], 2, Kind::Double).set_requires_grad(true);
    let g = Gaussian { mean: mu.shallow_clone(), std: t2(&[0.5, 2.0], 2, Kind::Double) };
    g.log_prob(&t2(&[0.7, 0.3], 2, Kind::Double)).sum(Kind::Double).backward();
    let d = f64s(&mu.grad());
    assert!((d[0] - 0.5 / 0.25).abs() < 1e-12 && (d[1] - 0.4 / 4.0).abs() < 1e-12, "{d:?}");
}

#[test]
fn sample_is_seeded_detached_and_has_the_gaussians_moments() {
    let n = 40_000i64;
    let mean = Tensor::from_slice(&[1.5f32, -2.0, 0.0]).view([1, 3]).expand([n, 3], false).contiguous().set_requires_grad(true);
    let std = Tensor::from_slice(&[0.5f32, 3.0, 1e-3]).view([1, 3]).expand([n, 3], false).contiguous();
    let g = Gaussian { mean, std };
    let a = g.sample(&mut Rng::new(7));
    // libtorch's global generator plays no part: reseeding it changes nothing.
    {
        let _l = policy::global_rng_lock();
        tch::manual_seed(12345);
    }
    let b = g.sample(&mut Rng::new(7));
    assert!(a.equal(&b), "the same seed gave different samples");
    assert!(!a.equal(&g.sample(&mut Rng::new(8))), "another seed gave the same samples");
    assert!(!a.requires_grad() && a.kind() == Kind::Float && a.size() == vec![n, 3]);
    // Exactly mean + std * eps with eps = Rng::normal_tensor of the same seed.
    let eps = Rng::new(7).normal_tensor(&[n, 3]);
    assert!(a.equal(&(g.mean.detach() + &g.std * eps)));
    // Column moments: standard error of the mean sigma / sqrt(n) ~ 0.005 sigma.
    let m = f64s(&a.mean_dim(0, false, Kind::Double));
    let s = f64s(&a.to_kind(Kind::Double).std_dim(0, true, false));
    for (j, (mu, sd)) in [(1.5, 0.5), (-2.0, 3.0), (0.0, 1e-3)].into_iter().enumerate() {
        assert!((m[j] - mu).abs() < 0.03 * sd, "column {j}: mean {} vs {mu}", m[j]);
        assert!((s[j] / sd - 1.0).abs() < 0.02, "column {j}: std {} vs {sd}", s[j]);
    }
    // f64 tensors get f64 noise of the same sequence.
    let g64 = Gaussian { mean: Tensor::zeros([2, 2], (Kind::Double, tch::Device::Cpu)), std: Tensor::ones([2, 2], (Kind::Double, tch::Device::Cpu)) };
    let mut r = Rng::new(3);
    let want: Vec<f64> = (0..4).map(|_| r.normal()).collect();
    assert_eq!(f64s(&g64.sample(&mut Rng::new(3))), want);
}

fn models() -> Vec<(&'static str, PolicyConfig)> {
    vec![
        ("flygm", flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted)),
        ("flygm_gated", flygm_cfg(Descriptors::PerSuperClass, Update::Gated, Weights::Weighted)),
        ("snn", spiking_snn_cfg()),
        ("mlp", mlp_cfg()),
    ]
}

/// The test SNN with a lower firing threshold: untrained, with PyTorch's initialisation, the
/// default threshold leaves the deeper layers almost silent, so their state would not show in
/// the outputs and the state tests would prove nothing for the SNN.
fn spiking_snn_cfg() -> PolicyConfig {
    let mut c = snn_cfg();
    if let policy::ModelConfig::Snn(s) = &mut c.model {
        s.v_threshold = SNN_THRESHOLD;
    }
    c
}
const SNN_THRESHOLD: f64 = 0.1;

/// A policy whose normaliser has seen nothing (so it passes `obs_seq`'s raw observations,
/// mean 3 and std 2, through): inputs strong enough that the untrained SNN spikes in every
/// layer, so that its state shows in its outputs.
fn build(cfg: &PolicyConfig, seed: u64) -> Box<dyn Policy> {
    tch::set_num_threads(1);
    let g = matches!(cfg.model, policy::ModelConfig::Flygm(_)).then(|| graph(40, Weights::Weighted));
    models::build(cfg, g, seed).unwrap()
}

/// `steps` observation batches `[b, OBS]` (raw: mean 3, std 2), from our own generator.
fn obs_seq(steps: usize, b: usize, seed: u64) -> Vec<Tensor> {
    let mut r = Rng::new(seed);
    (0..steps).map(|_| r.normal_tensor(&[b as i64, OBS as i64]) * 2.0 + 3.0).collect()
}

/// The means and stds of each step, `[steps][b, 2 ACT]` as f64 rows.
fn run(p: &mut dyn Policy, obs: &[Tensor]) -> Vec<Tensor> {
    obs.iter()
        .map(|o| {
            let g = tch::no_grad(|| p.step(o));
            Tensor::cat(&[g.mean, g.std], 1).to_kind(Kind::Double)
        })
        .collect()
}

fn max_diff(a: &[Tensor], b: &[Tensor]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs().max().double_value(&[])).fold(0.0, f64::max)
}

#[test]
fn an_explicit_initial_state_is_a_reset_and_state_covers_the_batch() {
    let obs = obs_seq(5, 3, 1);
    for (name, cfg) in models() {
        let mut p = build(&cfg, 2);
        p.reset();
        let want = run(p.as_mut(), &obs);
        // The state after a step is the whole state of that batch, along the declared dims.
        let s = p.state();
        let dims = p.state_batch_dims();
        assert_eq!(s.len(), dims.len(), "{name}");
        for (t, &d) in s.iter().zip(&dims) {
            assert_eq!(t.size()[d as usize], 3, "{name}: state {:?}, environment dim {d}", t.size());
        }
        let init = p.initial_state(3);
        assert_eq!(init.len(), dims.len(), "{name}");
        for (i, t) in init.iter().zip(&s) {
            assert_eq!((i.size(), i.kind()), (t.size(), t.kind()), "{name}");
        }
        // From a non-trivial state (left by the run above): set_state(initial_state) == reset.
        p.set_state(p.initial_state(3));
        assert_eq!(max_diff(&run(p.as_mut(), &obs), &want), 0.0, "{name}: set_state(initial_state(3)) is not reset()");
        // reset_where on a cleared (empty) state does nothing.
        p.reset();
        p.reset_where(&[true, false, true]);
        assert_eq!(max_diff(&run(p.as_mut(), &obs), &want), 0.0, "{name}: reset_where on an empty state changed something");
        if name != "mlp" {
            // Not vacuous: carrying the state on gives other outputs than clearing it.
            let d = max_diff(&run(p.as_mut(), &obs), &want);
            assert!(d > 1e-3, "{name}: the state does not matter ({d})");
        }
    }
}

#[test]
fn selected_states_replay_each_half_of_the_batch() {
    const TOL: f64 = 1e-5; // the halves run with another batch size, so GEMMs may round differently
    let warm = obs_seq(4, 4, 2);
    let obs = obs_seq(4, 4, 3);
    for (name, cfg) in models() {
        let mut p = build(&cfg, 3);
        p.reset();
        run(p.as_mut(), &warm);
        let s = p.state();
        let dims = p.state_batch_dims();
        let full = run(p.as_mut(), &obs);
        for halves in [[vec![0i64, 1], vec![2, 3]], [vec![3, 0], vec![1, 2]]] {
            let parts: Vec<Vec<Tensor>> = halves.iter().map(|e| state::select(&s, &dims, e)).collect();
            // Joining the parts gives the state of the environments in the parts' order.
            let order: Vec<i64> = halves.concat();
            let joined = state::cat(&parts, &dims);
            assert_eq!(joined.len(), s.len());
            for ((j, t), &d) in joined.iter().zip(&s).zip(&dims) {
                assert!(j.equal(&t.index_select(d, &Tensor::from_slice(&order))), "{name}: cat(select) is not the selected state");
            }
            for (envs, part) in halves.iter().zip(parts) {
                assert!(part.iter().all(|t| !t.requires_grad()), "{name}: selected state not detached");
                let idx = Tensor::from_slice(envs);
                p.set_state(part);
                let got = run(p.as_mut(), &obs.iter().map(|o| o.index_select(0, &idx)).collect::<Vec<_>>());
                let want: Vec<Tensor> = full.iter().map(|f| f.index_select(0, &idx)).collect();
                let d = max_diff(&got, &want);
                assert!(d < TOL, "{name}: environments {envs:?} replayed from their selected state differ by {d}");
                if name != "mlp" {
                    p.set_state(p.initial_state(2));
                    let cleared = run(p.as_mut(), &obs.iter().map(|o| o.index_select(0, &idx)).collect::<Vec<_>>());
                    assert!(max_diff(&cleared, &want) > 1e-3, "{name}: the selected state does not matter");
                }
            }
        }
        // The whole state joined from its halves restores the full batch exactly.
        let joined = state::cat(&[state::select(&s, &dims, &[0, 1]), state::select(&s, &dims, &[2, 3])], &dims);
        p.set_state(joined);
        assert_eq!(max_diff(&run(p.as_mut(), &obs), &full), 0.0, "{name}");
    }
}

#[test]
fn done_masking_clears_only_the_finished_environment() {
    const T: usize = 7;
    const DONE_AT: usize = 3;
    for (name, cfg) in models().into_iter().filter(|(n, _)| *n != "mlp") {
        let mut p = build(&cfg, 4);
        let a = obs_seq(T, 2, 5);
        // The same observations, except env 0's before its episode ends.
        let other = obs_seq(T, 2, 6);
        let b: Vec<Tensor> = (0..T).map(|t| if t < DONE_AT { Tensor::cat(&[other[t].narrow(0, 0, 1), a[t].narrow(0, 1, 1)], 0) } else { a[t].shallow_clone() }).collect();
        let episode = |p: &mut dyn Policy, obs: &[Tensor], mask: bool| -> Vec<Tensor> {
            p.reset();
            let mut out = run(p, &obs[..DONE_AT]);
            if mask {
                p.reset_where(&[true, false]);
            }
            out.extend(run(p, &obs[DONE_AT..]));
            out
        };
        let ra = episode(p.as_mut(), &a, true);
        let rb = episode(p.as_mut(), &b, true);
        let env = |r: &[Tensor], e: i64| -> Vec<Tensor> { r[DONE_AT..].iter().map(|x| x.narrow(0, e, 1)).collect() };
        assert_eq!(max_diff(&env(&ra, 0), &env(&rb, 0)), 0.0, "{name}: env 0's outputs after its reset depend on its observations before");
        assert_eq!(max_diff(&env(&ra, 1), &env(&rb, 1)), 0.0, "{name}: env 1 depends on env 0");
        // Env 0 after the reset is a fresh single-environment episode from DONE_AT.
        p.reset();
        let fresh = run(p.as_mut(), &a[DONE_AT..].iter().map(|o| o.narrow(0, 0, 1)).collect::<Vec<_>>());
        let d = max_diff(&env(&ra, 0), &fresh);
        assert!(d < 1e-5, "{name}: env 0 after reset_where differs from a fresh episode by {d}");
        // Env 1 carried on: the same as without any reset.
        let unmasked = episode(p.as_mut(), &a, false);
        assert_eq!(max_diff(&env(&ra, 1), &env(&unmasked, 1)), 0.0, "{name}: reset_where([true, false]) touched env 1");
        // Not vacuous: without the reset, env 0's earlier observations do matter.
        let unmasked_b = episode(p.as_mut(), &b, false);
        assert!(max_diff(&env(&unmasked, 0), &env(&unmasked_b, 0)) > 1e-3, "{name}: the past does not matter, the test proves nothing");
    }
}

fn value_inputs() -> (Tensor, Tensor) {
    let mut r = Rng::new(21);
    let x = r.normal_tensor(&[64, OBS as i64]);
    let w = Tensor::from_slice(&[0.8f32, -0.5, 0.3, 0.0, 1.0, -0.7]);
    let y = (x.matmul(&w) * 1.5).sin() + 0.5;
    (x, y)
}

#[test]
fn value_net_is_seeded_saves_and_learns() {
    tch::set_num_threads(1);
    let cfg = ValueConfig { hidden: vec![32, 32, 16], layer_norm: true };
    let (x, y) = value_inputs();
    let v = ValueNet::new(OBS, &cfg, 1).unwrap();
    let out = v.forward(&x);
    assert_eq!(out.size(), vec![64]);
    assert!(out.equal(&ValueNet::new(OBS, &cfg, 1).unwrap().forward(&x)), "same seed, different network");
    let mut other = ValueNet::new(OBS, &cfg, 2).unwrap();
    assert!(!out.equal(&other.forward(&x)), "the seed does not matter");
    let names: Vec<String> = v.named_tensors().into_iter().map(|(k, _)| k).collect();
    assert!(names.iter().all(|k| k.starts_with("value/")) && names.contains(&"value/layer_norm.weight".to_string()), "{names:?}");
    let plain = ValueNet::new(OBS, &ValueConfig { hidden: vec![8], layer_norm: false }, 1).unwrap();
    assert!(!plain.named_tensors().iter().any(|(k, _)| k.contains("layer_norm")));

    // Save / load: another seed's network takes the weights and gives the same outputs.
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("value.safetensors");
    v.save(&f).unwrap();
    other.load(&f).unwrap();
    assert!(other.forward(&x).equal(&out), "reloaded network differs");
    // A file of another architecture is refused and leaves the network as it was.
    let mut wide = ValueNet::new(OBS, &ValueConfig { hidden: vec![64, 32, 16], layer_norm: true }, 3).unwrap();
    let before = wide.forward(&x);
    assert!(wide.load(&f).is_err());
    assert!(wide.forward(&x).equal(&before));
    let stored = v.named_tensors();
    let missing = |k: &str| if k == "value/out.bias" { None } else { stored.iter().find(|(n, _)| n == k).map(|(_, t)| t.shallow_clone()) };
    assert!(wide.load_named(&missing).is_err() && wide.forward(&x).equal(&before));

    // Gradient flows: a few AdamW steps on a fixed regression target cut the MSE.
    let v = ValueNet::new(OBS, &cfg, 1).unwrap();
    let mut opt = AdamW::new(v.var_store(), 3e-3, 0.0);
    let mse = |v: &ValueNet| (v.forward(&x) - &y).square().mean(Kind::Float);
    let first = mse(&v).double_value(&[]);
    for _ in 0..60 {
        let l = mse(&v);
        opt.zero_grad();
        l.backward();
        opt.step().unwrap();
    }
    let last = mse(&v).double_value(&[]);
    assert!(last < 0.3 * first, "value MSE {first} -> {last} (want -70%)");
}

#[test]
fn clip_grad_norm_returns_the_norm_and_scales_to_the_limit() {
    let a = Tensor::from_slice(&[3.0f32, 0.0]).set_requires_grad(true);
    let b = Tensor::from_slice(&[4.0f32]).set_requires_grad(true);
    let unused = Tensor::from_slice(&[1.0f32]).set_requires_grad(true);
    let vars = [a.shallow_clone(), b.shallow_clone(), unused];
    let loss = || ((&a * &a).sum(Kind::Float) + (&b * &b).sum(Kind::Float)) * 0.5; // grads: a, b
    loss().backward();
    assert_eq!(clip_grad_norm(&vars, 10.0), 5.0);
    assert_eq!(f64s(&a.grad()), vec![3.0, 0.0], "clipped below the limit");
    let n = clip_grad_norm(&vars, 1.0);
    assert_eq!(n, 5.0);
    let c = 1.0 / (5.0 + 1e-6);
    let (ga, gb) = (f64s(&a.grad()), f64s(&b.grad()));
    assert!((ga[0] - 3.0 * c).abs() < 1e-6 && (gb[0] - 4.0 * c).abs() < 1e-6, "{ga:?} {gb:?}");
    assert!((clip_grad_norm(&vars, 100.0) - 1.0).abs() < 1e-6);
}

#[test]
fn snapshots_round_trip_and_damaged_or_foreign_ones_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("scratch");
    assert!(snapshot::load(&d, "ppo_resume", "f/1", "k").unwrap().is_none(), "no snapshot yet");
    let tensors = |x: f32| vec![("a/w".to_string(), Tensor::from_slice(&[x, 2.0, 3.0]).view([3, 1])), ("steps".to_string(), Tensor::from_slice(&[7i64]))];
    let meta = |u: usize| json!({"update": u, "lr": snapshot::f64_bits(0.1), "nested": {"x": [1, 2]}});
    snapshot::save(&d, "ppo_resume", "f/1", "k", meta(1), tensors(1.0), 1).unwrap();
    // Another snapshot name in the same folder is independent.
    snapshot::save(&d, "il_resume", "g/1", "k", json!({}), tensors(9.0), 1).unwrap();
    snapshot::save(&d, "ppo_resume", "f/1", "k", meta(2), tensors(5.0), 2).unwrap();
    let mut files: Vec<String> = std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    files.sort();
    assert_eq!(files, ["il_resume.json", "il_resume_e00001.safetensors", "ppo_resume.json", "ppo_resume_e00002.safetensors"], "older generation not removed, or temporary files left");
    let (m, t) = snapshot::load(&d, "ppo_resume", "f/1", "k").unwrap().unwrap();
    assert_eq!(m, meta(2));
    assert_eq!(snapshot::from_bits(&m["lr"], "lr").unwrap(), 0.1);
    assert_eq!(t.len(), 2);
    assert!(t["a/w"].equal(&tensors(5.0)[0].1) && t["steps"].equal(&tensors(5.0)[1].1));
    assert_eq!(snapshot::load(&d, "il_resume", "g/1", "k").unwrap().unwrap().1["a/w"].double_value(&[0, 0]), 9.0);

    // Foreign: another key or format.
    let e = snapshot::load(&d, "ppo_resume", "f/1", "other").unwrap_err();
    assert!(format!("{e:#}").contains("another run"), "{e:#}");
    assert!(snapshot::load(&d, "ppo_resume", "f/2", "k").is_err());
    // Damaged: one flipped byte in the tensor file; a truncated JSON; a missing tensor file.
    let tf = d.join("ppo_resume_e00002.safetensors");
    let good = std::fs::read(&tf).unwrap();
    let mut bad = good.clone();
    let at = bad.len() - 3;
    bad[at] ^= 0x10;
    std::fs::write(&tf, &bad).unwrap();
    let e = snapshot::load(&d, "ppo_resume", "f/1", "k").unwrap_err();
    assert!(format!("{e:#}").contains("damaged"), "{e:#}");
    std::fs::write(&tf, &good).unwrap();
    assert!(snapshot::load(&d, "ppo_resume", "f/1", "k").unwrap().is_some());
    let jf = d.join("ppo_resume.json");
    let text = std::fs::read_to_string(&jf).unwrap();
    std::fs::write(&jf, &text[..text.len() / 2]).unwrap();
    assert!(snapshot::load(&d, "ppo_resume", "f/1", "k").is_err());
    std::fs::write(&jf, &text).unwrap();
    std::fs::remove_file(&tf).unwrap();
    assert!(snapshot::load(&d, "ppo_resume", "f/1", "k").is_err());
}

#[test]
fn parquet_logs_hold_the_columns_and_leave_no_temporary_file() {
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("ppo_updates.parquet");
    logs::write_parquet(&f, vec![("update", logs::i64s([1, 2, 3])), ("loss", logs::f64s([0.5, f64::NAN, -1.0])), ("early_stop", logs::bools([false, true, false]))]).unwrap();
    let files: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(files, [std::ffi::OsString::from("ppo_updates.parquet")]);
    let batch = ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(&f).unwrap()).unwrap().build().unwrap().next().unwrap().unwrap();
    assert_eq!(batch.num_rows(), 3);
    let names: Vec<String> = batch.schema().fields().iter().map(|x| x.name().clone()).collect();
    assert_eq!(names, ["update", "loss", "early_stop"]);
    let b = batch.column(2).as_any().downcast_ref::<arrow_array::BooleanArray>().unwrap();
    assert!(b.value(1) && !b.value(0));
    // Columns of different lengths are an error, not a file.
    let g = dir.path().join("bad.parquet");
    assert!(logs::write_parquet(&g, vec![("a", logs::i64s([1])), ("b", logs::i64s([1, 2]))]).is_err());
    assert!(!g.exists());
}
