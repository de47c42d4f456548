//! The roofline of one FlyGM training update on this machine: the FLOPs and bytes of each part
//! of the update (counted from the model's shapes: `flypipe_nn::roofline`), the time each part
//! takes inside a real update (the shim's kernel clock times the sparse product and `f_psi`'s
//! fused layers; the rest is the difference), and the machine's limits measured here
//! (libtorch `mm` at a size that reaches its SGEMM rate, the `f_psi` GEMM's own shape, and the
//! memory bandwidth of a large copy), at 1 and 2 libtorch threads. Printed per part: achieved
//! GFLOP/s, its fraction of the SGEMM rate, and its fraction of its roofline bound (the slower of
//! compute at the SGEMM rate and traffic at the copy bandwidth). The whole update's line is the
//! one the speed goal is about.
//!
//! `cargo bench --workspace --bench roofline` (demo size: 2,000 neurons, B = 8, 8 steps, the
//! paper's C = 32, K = 4); `FLYPIPE_BENCH_NEURONS=139255` for v783 size (the graph build needs
//! several GB and minutes, once: cached under `$CARGO_TARGET_TMPDIR`), `FLYPIPE_BENCH_BATCH`
//! (default 8), `FLYPIPE_BENCH_SEQ` (default 8), `FLYPIPE_BENCH_REPS` (default 5, median),
//! `FLYPIPE_BENCH_THREADS` (default `1,2`). Last, two 1-thread updates run at once in two
//! processes: their combined throughput against one alone is the most that two threads inside
//! one instance could give on this machine (shared caches, memory bandwidth, the hypervisor). The v783 update's counted FLOPs are always printed
//! (from the synthetic stand-in's size at 139,255 neurons; nothing is timed at that size unless
//! asked).
//!
//! The graph is the synthetic stand-in through the real `connectome` stage code: labelled
//! synthetic, never FlyWire.

use flypipe_nn::graph::{ModelGraph, Weights};
use flypipe_nn::fused::{linear_act, Act};
use flypipe_nn::il::{il_loss, KlDirection};
use flypipe_nn::optim::AdamW;
use flypipe_nn::models;
use flypipe_nn::policy::{self, ModelConfig, PolicyConfig};
use flypipe_nn::roofline::{bound, flygm_params, flygm_update, sparse_kernel_isa, take_kernel_times, FlyGmShape, PartCost};
use std::path::Path;
use std::time::Instant;
use tch::{Kind, Tensor};

const OBS: usize = 224;
const ACT: usize = 48;
#[path = "common/fixtures.rs"]
mod fixtures;
use fixtures::{C, D, DEC, ENC, K, PSI};

fn env_or<T: std::str::FromStr>(k: &str, d: T) -> T {
    std::env::var(k).ok().and_then(|s| s.parse().ok()).unwrap_or(d)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

/// Seconds of each of `reps` runs of `f`, after one warm-up run.
fn samples(reps: usize, mut f: impl FnMut()) -> Vec<f64> {
    f();
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect()
}

/// Median seconds of `reps` runs of `f` after one warm-up run.
fn time(reps: usize, f: impl FnMut()) -> f64 {
    median(samples(reps, f))
}

/// The CPU's model name and its widest vector instruction set (what the shim's kernels pick).
fn cpu() -> (String, &'static str) {
    let s = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = s.lines().find(|l| l.starts_with("model name")).and_then(|l| l.split(':').nth(1)).unwrap_or("?").trim().to_owned();
    let flags: Vec<&str> = s.lines().find(|l| l.starts_with("flags")).map(|l| l.split_whitespace().collect()).unwrap_or_default();
    let isa = if flags.contains(&"avx512f") {
        "avx512f"
    } else if flags.contains(&"fma") && flags.contains(&"avx2") {
        "fma (avx2)"
    } else {
        "baseline x86-64"
    };
    (model, isa)
}

/// Fastest of `reps` runs of `f` after one warm-up run, in seconds (for the machine's limits:
/// what it can do, not what it usually does beside other work).
fn best(reps: usize, f: impl FnMut()) -> f64 {
    samples(reps, f).into_iter().fold(f64::INFINITY, f64::min)
}

/// libtorch SGEMM rate (GFLOP/s) of `[m, k] x [k, n]`, best of `reps`.
fn gemm_gflops(m: i64, k: i64, n: i64, reps: usize) -> f64 {
    let a = Tensor::randn([m, k], (Kind::Float, tch::Device::Cpu));
    let b = Tensor::randn([k, n], (Kind::Float, tch::Device::Cpu));
    let mut y = Tensor::empty([m, n], (Kind::Float, tch::Device::Cpu));
    let s = best(reps, || {
        let _ = a.mm_out(&mut y, &b);
    });
    2.0 * (m * k * n) as f64 / s / 1e9
}

/// Memory bandwidth (GB/s) of copying 512 MiB (read + write counted), best of `reps`.
fn copy_gbs(reps: usize) -> f64 {
    let n = 128 << 20;
    let a = Tensor::ones([n], (Kind::Float, tch::Device::Cpu));
    let mut b = Tensor::zeros([n], (Kind::Float, tch::Device::Cpu));
    let s = best(reps, || {
        b.copy_(&a);
    });
    2.0 * 4.0 * n as f64 / s / 1e9
}

fn config() -> PolicyConfig {
    PolicyConfig {
        obs_dim: OBS,
        act_dim: ACT,
        norm_clip: 10.0,
        norm_eps: 1e-8,
        min_std: 1e-3,
        blind: vec![],
        model: ModelConfig::Flygm(fixtures::paper_flygm()),
    }
}

fn shape(n: usize, edges: usize, aff: usize, eff: usize, b: usize, t: usize) -> FlyGmShape {
    let mut s = FlyGmShape {
        neurons: n,
        edges,
        afferent: aff,
        efferent: eff,
        obs: OBS,
        act: ACT,
        channels: C,
        rounds: K,
        enc_dim: ENC,
        descriptor_dim: D,
        psi_hidden: PSI.to_vec(),
        dec_hidden: DEC.to_vec(),
        batch: b,
        steps: t,
        params: 0,
    };
    s.params = flygm_params(&s);
    s
}

/// Seconds per update of each part (the names of `flypipe_nn::roofline::flygm_update`): the
/// whole update timed, the sparse product and `f_psi` (the fused layers) by the shim's kernel
/// clock inside it, the rest the difference.
fn measure(graph: &Path, b: usize, t: usize, reps: usize) -> anyhow::Result<(FlyGmShape, Vec<(&'static str, f64)>)> {
    let g = ModelGraph::read(graph, Weights::Weighted)?;
    let s = shape(g.n(), g.w.nnz(), g.afferent.len(), g.efferent.len(), b, t);
    let opts = (Kind::Float, tch::Device::Cpu);
    tch::manual_seed(3);
    let mut p = models::build(&config(), Some(g), 0)?;
    let real: usize = p.var_store().trainable_variables().iter().map(|t| t.numel()).sum();
    anyhow::ensure!(s.params == real, "flygm_params counts {} parameters, the model has {real}", s.params);
    let mut opt = AdamW::new(p.var_store(), 1e-4, 0.0);
    let obs: Vec<Tensor> = (0..t).map(|_| Tensor::randn([b as i64, OBS as i64], opts)).collect();
    let mu = Tensor::zeros([b as i64, ACT as i64], opts);
    let sd = Tensor::ones([b as i64, ACT as i64], opts) * 0.1;
    let mut rows: Vec<[f64; 7]> = vec![];
    for r in 0..reps + 1 {
        p.reset();
        take_kernel_times();
        let t0 = Instant::now();
        let mut loss = Tensor::zeros([], opts);
        for o in &obs {
            let g = p.step(o);
            loss = loss + il_loss(&g, &mu, &sd, 1.0, 1.0, KlDirection::PolicyExpert).total;
        }
        let t1 = Instant::now();
        let kf = take_kernel_times();
        opt.zero_grad();
        loss.backward();
        let t2 = Instant::now();
        let kb = take_kernel_times();
        opt.step()?;
        let t3 = Instant::now();
        anyhow::ensure!(kf.sparse_fwd.calls as usize == t * K && kb.sparse_bwd.calls as usize == t * K, "the kernel clock saw {kf:?} / {kb:?}");
        let (fw, bw) = ((t1 - t0).as_secs_f64(), (t2 - t1).as_secs_f64());
        let (sf, pf) = (kf.sparse_fwd.seconds, kf.linear_fwd.seconds);
        let (sb, pb) = (kb.sparse_bwd.seconds, kb.linear_bwd.seconds);
        if r > 0 {
            rows.push([sf, sb, pf, pb, fw - sf - pf, bw - sb - pb, (t3 - t2).as_secs_f64()]);
        }
    }
    let names = ["sparse_fwd", "sparse_bwd", "f_psi_fwd", "f_psi_bwd", "rest_fwd", "rest_bwd", "optimizer"];
    Ok((s, names.iter().enumerate().map(|(i, &n)| (n, median(rows.iter().map(|r| r[i]).collect()))).collect()))
}

/// One fused `f_psi` layer's forward at the update's shape (`[N B, 32] -> 32`) with each
/// activation and bias form, against the bare GEMM: what the bias and activation cost.
fn psi_layer_pieces(n: usize, b: usize, reps: usize) {
    let opts = (Kind::Float, tch::Device::Cpu);
    let rows = (n * b) as i64;
    let x = Tensor::randn([rows, C as i64], opts);
    let w = Tensor::randn([C as i64, C as i64], opts) * 0.2;
    let bias = Tensor::randn([C as i64], opts);
    let bias_rows = Tensor::randn([n as i64, C as i64], opts);
    let mut y = Tensor::empty([rows, C as i64], opts);
    let us = |s: f64| s * 1e6;
    let gemm = time(reps, || {
        let _ = x.mm_out(&mut y, &w.tr());
    });
    let mut line = format!("  one f_psi layer forward, us per call: GEMM alone {:.0}", us(gemm));
    tch::no_grad(|| {
        for (name, act, bias, group) in [("identity", Act::Identity, &bias, 1), ("relu", Act::Relu, &bias, 1), ("relu, bias per neuron", Act::Relu, &bias_rows, b), ("tanh", Act::Tanh, &bias, 1)] {
            let t = time(reps, || {
                let _ = linear_act(&x, &w, bias, group, act).unwrap();
            });
            line += &format!("; {name} {:.0}", us(t));
        }
    });
    println!("{line}");
    // The same layer forward and backward on each kernel this CPU can run (the fma kernel here
    // is what an AVX2 machine runs, on this machine's caches and clock).
    let flops = 3.0 * 2.0 * rows as f64 * (C * C) as f64;
    let mut line = String::from("  one f_psi layer forward + backward (relu, bias per neuron) per kernel, us per call (GFLOP/s):");
    let x = x.set_requires_grad(true);
    let bias_rows = bias_rows.set_requires_grad(true);
    let w = w.set_requires_grad(true);
    for isa in ["avx512f", "fma", "default"] {
        if !flypipe_nn::fused::force_kernel(Some(isa)) {
            continue;
        }
        let t = time(reps, || {
            linear_act(&x, &w, &bias_rows, b, Act::Relu).unwrap().sum(Kind::Float).backward();
        });
        line += &format!(" {isa} {:.0} ({:.1})", us(t), flops / t / 1e9);
    }
    flypipe_nn::fused::force_kernel(None);
    println!("{line}");
}

/// Seconds per IL update of `il::train_with` on a synthetic dataset (TEST DATA: sinusoid
/// observations, constant teacher) at the bench's shapes, with the batch in `parts` parts (2: the
/// second on a replica on another thread); one epoch of `updates` updates, validation excluded
/// by timing a zero-update run and subtracting it.
fn il_update_seconds(graph: &Path, b: usize, t: usize, parts: usize, updates: usize) -> anyhow::Result<f64> {
    use flypipe_dataset::Demonstrations;
    use flypipe_nn::il::{self, Balance, IlParams, SelectBy, SplitRule, WindowOrder};
    let spec = Demonstrations { obs_dim: OBS, act_dim: ACT, episodes: 24, len: 100, start: "rest", control_dt: 0.002, data_source: "test data: roofline bench", obs_doc: "test data: sinusoids", heldout: 0 };
    let data = spec.build(|e, s| ((0..OBS).map(|i| ((i * 7 + e * 3 + s) as f32 * 0.05).sin()).collect(), vec![0.1; ACT], vec![0.2; ACT]));
    let p = |seqs: usize| IlParams {
        epochs: 1,
        batch_size: b,
        seq_len: t,
        burn_in: 0,
        lr: 1e-4,
        weight_decay: 0.01,
        decay_on: flypipe_nn::optim::DecayOn::Weights,
        grad_clip: 1.0,
        alpha: 1.0,
        lambda0: 10.0,
        lambda_steps: 100.0,
        plateau_factor: 0.5,
        plateau_patience: 5,
        plateau_threshold: 1e-4,
        min_lr: 0.0,
        val_fraction: 0.2,
        split_seed: 0,
        max_sequences_per_epoch: seqs,
        max_val_sequences: b,
        select_by: SelectBy::Kl,
        kl_direction: KlDirection::PolicyExpert,
        balance: Balance::Sum,
        split: SplitRule::Random,
        closed_loop_every: 0,
        order: WindowOrder::Shuffled,
        ema: 0.0,
        batch_parts: parts,
    };
    let run = |seqs: usize| -> anyhow::Result<f64> {
        let mut pol = models::build(&config(), Some(ModelGraph::read(graph, Weights::Weighted)?), 0)?;
        let mut rep = models::build(&config(), Some(ModelGraph::read(graph, Weights::Weighted)?), 0)?;
        let replica: Option<&mut dyn policy::Policy> = if parts == 2 { Some(rep.as_mut()) } else { None };
        let mut opts = il::TrainOptions { replica, ..Default::default() };
        let t0 = Instant::now();
        il::train_with(pol.as_mut(), &data, &p(seqs), 0, &mut opts, |_| {}, |_| {})?;
        Ok(t0.elapsed().as_secs_f64())
    };
    // max_sequences_per_epoch 0 means all: the baseline is one update's worth.
    let base = run(b)?;
    let full = run((updates + 1) * b)?;
    Ok((full - base) / updates as f64)
}

fn print_counts(title: &str, parts: &[PartCost]) {
    let (f, by): (f64, f64) = parts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.flops, a.1 + p.bytes));
    println!("{title}: {:.2} GFLOP, {:.0} MB compulsory traffic per update", f / 1e9, by / 1e6);
    for p in parts {
        println!("  {:11} {:9.3} GFLOP {:9.1} MB  {:6.2} FLOP/B  ({} calls)", p.name, p.flops / 1e9, p.bytes / 1e6, p.intensity(), p.calls);
    }
}

fn main() -> anyhow::Result<()> {
    let n: usize = env_or("FLYPIPE_BENCH_NEURONS", 2000);
    let b: usize = env_or("FLYPIPE_BENCH_BATCH", 8);
    let t: usize = env_or("FLYPIPE_BENCH_SEQ", 8);
    let reps: usize = env_or("FLYPIPE_BENCH_REPS", 5);
    let threads: Vec<i32> = std::env::var("FLYPIPE_BENCH_THREADS").unwrap_or_else(|_| "1,2".into()).split(',').filter_map(|s| s.parse().ok()).collect();
    assert!(flypipe_nn::memory::keep_freed_memory(), "mallopt refused");
    if let Ok(dir) = std::env::var("FLYPIPE_BENCH_CHILD") {
        // One of two concurrent 1-thread updates: print its time per update.
        tch::set_num_threads(1);
        let (_, times) = measure(Path::new(&dir), b, t, reps)?;
        println!("{}", times.iter().map(|x| x.1).sum::<f64>());
        return Ok(());
    }
    let (model, isa) = cpu();
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("CPU: {model}; vector ISA {isa} (sparse kernel: {}, dense kernel: {}),", sparse_kernel_isa(), flypipe_nn::fused::kernel_isa());
    println!("  {} logical CPUs; load average {}", std::thread::available_parallelism().map_or(0, |p| p.get()), load.split_whitespace().next().unwrap_or("?"));
    println!("FlyGM C={C} K={K} d_enc={ENC} D={D} f_psi {PSI:?} dec {DEC:?}, batch {b} x {t} steps, obs {OBS}, act {ACT}; median of {reps}");
    // v783 size, counted only: the synthetic stand-in at 139,255 neurons has 2,696,459 edges;
    // afferent and efferent as FlyWire's flow classes (flywire.md: ~19,300 and ~1,491).
    print_counts("v783 size (139,255 neurons, 2,696,459 edges, 19,300 afferent, 1,491 efferent; counted)", &flygm_update(&shape(139_255, 2_696_459, 19_300, 1_491, b, t)));
    let graph = fixtures::synthetic_graph(n)?;
    let mut whole = vec![];
    for &th in &threads {
        tch::set_num_threads(th);
        let sgemm = gemm_gflops(2048, 2048, 2048, reps);
        let psi_gemm = gemm_gflops((n * b) as i64, C as i64, PSI[0] as i64, reps);
        let bw = copy_gbs(reps);
        let (s, times) = measure(&graph, b, t, reps)?;
        let parts = flygm_update(&s);
        if th == threads[0] {
            print_counts(&format!("this graph ({} neurons, {} edges, {} afferent, {} efferent; synthetic stand-in)", s.neurons, s.edges, s.afferent, s.efferent), &parts);
        }
        println!("threads {th}: SGEMM (2048^3) {sgemm:.1} GFLOP/s; GEMM at f_psi's shape ([{}, {C}] x [{C}, {}]) {psi_gemm:.1} GFLOP/s; copy bandwidth {bw:.1} GB/s", n * b, PSI[0]);
        println!("  {:11} {:>9} {:>9} {:>8} {:>9} {:>8}  limit", "part", "ms", "GFLOP/s", "%SGEMM", "bound ms", "%bound");
        let (mut tf, mut tt, mut tb) = (0.0, 0.0, 0.0);
        for p in &parts {
            let sec = times.iter().find(|x| x.0 == p.name).map(|x| x.1).unwrap();
            let (bsec, limit) = bound(p, sgemm, bw);
            let gf = p.flops / sec / 1e9;
            println!("  {:11} {:9.1} {:9.2} {:7.1}% {:9.2} {:7.1}%  {limit}", p.name, sec * 1e3, gf, 100.0 * gf / sgemm, bsec * 1e3, 100.0 * bsec / sec);
            (tf, tt, tb) = (tf + p.flops, tt + sec, tb + bsec);
        }
        let gf = tf / tt / 1e9;
        println!("  {:11} {:9.1} {:9.2} {:7.1}% {:9.2} {:7.1}%  (goal: >= 50% of SGEMM)", "update", tt * 1e3, gf, 100.0 * gf / sgemm, tb * 1e3, 100.0 * tb / tt);
        psi_layer_pieces(n, b, reps);
        whole.push((th, tt, sgemm));
    }
    // What two cores give this workload at best: two independent 1-thread updates at once (two
    // processes, nothing shared), against one alone.
    if let Some(&(1, alone, _)) = whole.first() {
        let kids: Vec<_> = (0..2)
            .map(|_| std::process::Command::new(std::env::current_exe()?).env("FLYPIPE_BENCH_CHILD", &graph).stdout(std::process::Stdio::piped()).spawn())
            .collect::<Result<_, _>>()?;
        let mut each = vec![];
        for k in kids {
            let out = k.wait_with_output()?;
            anyhow::ensure!(out.status.success(), "a concurrent child failed");
            each.push(String::from_utf8_lossy(&out.stdout).trim().lines().last().unwrap_or("").parse::<f64>()?);
        }
        let mean = each.iter().sum::<f64>() / each.len() as f64;
        println!(
            "two 1-thread updates at once (two processes): {:.1} ms each against {:.1} ms alone, {:.2}x the throughput of one: the most 2 threads in one instance could give",
            mean * 1e3,
            alone * 1e3,
            2.0 * alone / mean
        );
    }
    // The IL loop itself, one part against two (each part on one libtorch thread).
    tch::set_num_threads(1);
    let updates: usize = env_or("FLYPIPE_BENCH_IL_UPDATES", 12);
    let one = il_update_seconds(&graph, b, t, 1, updates)?;
    if b >= 2 {
        let two = il_update_seconds(&graph, b, t, 2, updates)?;
        println!(
            "il::train_with, {updates} updates: batch_parts 1 {:.1} ms per update, batch_parts 2 (two threads) {:.1} ms: {:.2}x (goal: >= 1.7x)",
            one * 1e3,
            two * 1e3,
            one / two
        );
    } else {
        println!("il::train_with, {updates} updates: batch_parts 1 {:.1} ms per update; batch_parts 2 not timed (a batch of {b} has no second part)", one * 1e3);
    }
    if let (Some(a), Some(z)) = (whole.first(), whole.last()) {
        if a.0 != z.0 {
            println!(
                "update at {} threads vs {}: {:.2}x faster (goal: >= 1.7x at 2 vs 1); the machine's own SGEMM: {:.2}x",
                z.0,
                a.0,
                a.1 / z.1,
                z.2 / a.2
            );
        }
    }
    Ok(())
}
