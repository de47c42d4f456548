//! Per-control-step cost of FlyGM, the MLP, the SNN and the standard GNNs (App. H) on a
//! synthetic connectome: inference (forward only) and training (forward + IL loss + backward
//! over an 8-step sequence, per step), at batch 1 and 8, with the paper's sizes (FlyGM C = 32,
//! K = 4, d_enc = 32; the GNNs' dim / depth: gcn 16/4, edgecnn 4/2, gat 8/2, sage 16/4, pna
//! 4/2, FlyGM's encoder and decoder), and peak RSS.
//!
//! `cargo bench -p flypipe-nn --bench flygm_step` (demo size: 2,000 neurons), or
//! `FLYPIPE_BENCH_NEURONS=139255 cargo bench -p flypipe-nn --bench flygm_step` for v783 size
//! (the graph build needs several GB and minutes, once: it is cached under
//! `$CARGO_TARGET_TMPDIR/flypipe-nn-graph-<n>/`). `FLYPIPE_BENCH_THREADS` (default 2),
//! `FLYPIPE_BENCH_BATCHES` (default `1,8`), `FLYPIPE_BENCH_MODELS` (default `flygm,mlp,snn`;
//! also `gcn`, `edgecnn`, `gat`, `sage`, `pna`),
//! `FLYPIPE_BENCH_SEQ` (control steps per training sequence, default 8; 1 = one control step),
//! `FLYPIPE_BENCH_REPS` (default 5), `FLYPIPE_BENCH_KEEP_MEMORY=0` (measure without
//! `flypipe_nn::memory::keep_freed_memory`, which the il stage calls),
//! `FLYPIPE_BENCH_DEVICE` (`cpu`, the default, `cuda` or `cuda:N`: where the model computes, as
//! the stages' `device` parameter; on CUDA every timing ends with a device synchronisation and
//! the line adds the peak GPU memory of libtorch's caching allocator, allocated / reserved).
//! `scripts/gpu-check` runs it at full size on a GPU and on the CPU.
//!
//! On a 2-core machine shared with other work, run with `FLYPIPE_BENCH_THREADS=1`: libtorch's
//! intra-op threads then cost more in waiting than they gain (measured: a 2,000-neuron FlyGM
//! step 26 ms at 2 threads vs 2.3 ms at 1 under a load average of 4).
//!
//! Each (model, batch) runs in its own child process so that its peak RSS (VmHWM) is its own.
//! The graph is the synthetic stand-in through the real `connectome` stage code (threshold 5,
//! spectral-radius scaling): labelled synthetic, never FlyWire.

#[path = "common/fixtures.rs"]
mod fixtures;
use flypipe_nn::graph::{ModelGraph, Weights};
use flypipe_nn::il::il_loss;
use flypipe_nn::mlp::MlpConfig;
use flypipe_nn::snn::SnnConfig;
use flypipe_nn::models;
use flypipe_nn::policy::{ModelConfig, PolicyConfig, Topology};
use std::path::PathBuf;
use std::time::Instant;
use tch::nn::OptimizerConfig;
use tch::{Kind, Tensor};

const OBS: usize = 224; // the rollouts stage's observation (42 joints x 3, adhesion, body state, 16 reference frames)
const ACT: usize = 48; // 42 joints + 6 adhesion

fn vm_hwm_mib() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|k| k.parse::<f64>().ok())
        .map(|k| k / 1024.0)
        .unwrap_or(f64::NAN)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn cfg(model: &str) -> PolicyConfig {
    let m = match model {
        "flygm" => ModelConfig::Flygm(fixtures::paper_flygm()),
        "mlp" => ModelConfig::Mlp(MlpConfig { hidden: vec![512; 4] }),
        "snn" => ModelConfig::Snn(SnnConfig { widths: vec![32, 512, 512, 512, 512], tau: 2.0, v_threshold: 1.0, v_reset: 0.0, surrogate_alpha: 2.0 }),
        gnn @ ("gcn" | "edgecnn" | "gat" | "sage" | "pna") => {
            use flypipe_nn::gnn::{GnnConfig, GnnLayer};
            let (layer, dim, depth) = match gnn {
                "gcn" => (GnnLayer::Gcn, 16, 4),
                "edgecnn" => (GnnLayer::Edgeconv, 4, 2),
                "gat" => (GnnLayer::Gat, 8, 2),
                "sage" => (GnnLayer::Sage, 16, 4),
                _ => (GnnLayer::Pna, 4, 2),
            };
            ModelConfig::Gnn(GnnConfig { layer, dim, depth, enc_dim: 32, dec_hidden: vec![256], topology: Topology::Connectome })
        }
        other => panic!("unknown model {other}"),
    };
    PolicyConfig { obs_dim: OBS, act_dim: ACT, norm_clip: 10.0, norm_eps: 1e-8, min_std: 1e-3, blind: vec![], model: m }
}

fn child(dir: PathBuf, model: &str, b: usize, reps: usize, seq: usize, device: tch::Device) -> anyhow::Result<()> {
    let graph = match model {
        "flygm" => Some(ModelGraph::read(&dir, Weights::Weighted)?),
        "mlp" | "snn" => None,
        // The GNNs read the edges only.
        _ => Some(ModelGraph::read(&dir, Weights::Unweighted)?),
    };
    let info = graph.as_ref().map(|g| format!("{} neurons, {} edges, {} aff, {} eff", g.n(), g.w.nnz(), g.afferent.len(), g.efferent.len()));
    let mut p = models::build(&cfg(model), graph, 0)?;
    p.to_device(device);
    let n_params: i64 = p.var_store().trainable_variables().iter().map(|t| t.numel() as i64).sum();
    let mut opt = tch::nn::AdamW::default().build(p.var_store(), 1e-4)?;
    tch::manual_seed(1);
    // Observations are made on the CPU, as the environments make them; the model moves them.
    let obs: Vec<Tensor> = (0..seq).map(|_| Tensor::randn([b as i64, OBS as i64], (Kind::Float, tch::Device::Cpu))).collect();
    let mu = Tensor::zeros([b as i64, ACT as i64], (Kind::Float, device));
    let sd = Tensor::ones([b as i64, ACT as i64], (Kind::Float, device)) * 0.1;
    let on_gpu = device != tch::Device::Cpu;
    if on_gpu {
        flypipe_nn::device::reset_peak_memory(device)?;
    }
    let sync = || flypipe_nn::device::synchronize(device);
    let (mut inf, mut fb, mut st) = (vec![], vec![], vec![]);
    for r in 0..reps + 1 {
        p.reset();
        let t = Instant::now();
        tch::no_grad(|| {
            for o in &obs {
                let g = p.step(o);
                // The action goes back to the CPU every step, as in closed loop.
                let _ = g.mean.double_value(&[0, 0]);
            }
        });
        let t_inf = t.elapsed().as_secs_f64();
        p.reset();
        let t = Instant::now();
        let mut loss = Tensor::zeros([], (Kind::Float, device));
        for o in &obs {
            let g = p.step(o);
            loss = loss + il_loss(&g, &mu, &sd, 1.0, 1.0, flypipe_nn::il::KlDirection::PolicyExpert).total;
        }
        opt.zero_grad();
        loss.backward();
        sync();
        let t_fb = t.elapsed().as_secs_f64();
        let t = Instant::now();
        opt.step();
        sync();
        let t_step = t.elapsed().as_secs_f64();
        if r > 0 {
            inf.push(t_inf);
            fb.push(t_fb);
            st.push(t_step);
        }
    }
    let ms = |v: Vec<f64>| median(v) * 1e3 / seq as f64;
    let gpu = if on_gpu {
        let m = flypipe_nn::device::peak_memory(device)?;
        format!("  peak GPU {:.0} / {:.0} MiB", m.allocated as f64 / 1048576.0, m.reserved as f64 / 1048576.0)
    } else {
        String::new()
    };
    println!(
        "{model:5} {device:?} B={b}  params {n_params:>9}  inference {:8.2} ms/step  train fwd+bwd {:8.2} ms/step ({:8.1} ms per {seq}-step sequence)  AdamW {:6.2} ms/update  peak RSS {:6.0} MiB{gpu}  [{}]",
        ms(inf),
        ms(fb.clone()),
        median(fb) * 1e3,
        median(st) * 1e3,
        vm_hwm_mib(),
        info.unwrap_or_else(|| "no graph".into())
    );
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let threads: i32 = std::env::var("FLYPIPE_BENCH_THREADS").ok().and_then(|s| s.parse().ok()).unwrap_or(2);
    let reps: usize = std::env::var("FLYPIPE_BENCH_REPS").ok().and_then(|s| s.parse().ok()).unwrap_or(5);
    let seq: usize = std::env::var("FLYPIPE_BENCH_SEQ").ok().and_then(|s| s.parse().ok()).unwrap_or(8);
    if let Ok(spec) = std::env::var("FLYPIPE_BENCH_CHILD") {
        // As the il stage does (FLYPIPE_BENCH_KEEP_MEMORY=0 to measure without).
        if std::env::var("FLYPIPE_BENCH_KEEP_MEMORY").map_or(true, |v| v != "0") {
            assert!(flypipe_nn::memory::keep_freed_memory(), "mallopt refused");
        }
        tch::set_num_threads(threads);
        let f: Vec<&str> = spec.split(',').collect();
        let device: flypipe_nn::device::DeviceSpec = std::env::var("FLYPIPE_BENCH_DEVICE").unwrap_or_else(|_| "cpu".into()).parse()?;
        return child(PathBuf::from(f[0]), f[1], f[2].parse()?, reps, seq, device.resolve()?);
    }
    let n: usize = std::env::var("FLYPIPE_BENCH_NEURONS").ok().and_then(|s| s.parse().ok()).unwrap_or(2000);
    let batches = std::env::var("FLYPIPE_BENCH_BATCHES").unwrap_or_else(|_| "1,8".into());
    let models = std::env::var("FLYPIPE_BENCH_MODELS").unwrap_or_else(|_| "flygm,mlp,snn".into());
    let graph = fixtures::synthetic_graph(n)?;
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("threads {threads}, obs {OBS}, act {ACT}, FlyGM C=32 K=4 d_enc=32 D=16 f_psi [32] dec [256]; median of {reps}; load average {}", load.split_whitespace().next().unwrap_or("?"));
    for model in models.split(',') {
        for b in batches.split(',') {
            let st = std::process::Command::new(std::env::current_exe()?)
                .env("FLYPIPE_BENCH_CHILD", format!("{},{model},{b}", graph.display()))
                .status()?;
            anyhow::ensure!(st.success(), "child {model} B={b} failed");
        }
    }
    Ok(())
}
