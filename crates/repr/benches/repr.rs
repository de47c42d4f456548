//! Full-size timing of the Appendix E analysis: N = 139,255 neurons (FAFB v783, its super_class
//! counts), C = 32 channels (pipeline.yaml `il.params.flygm.channels`), T = 340 control steps
//! (680 ms at the 2 ms step): 6.06 GB of f32 states. Prints the time of each step, then runs
//! [`flypipe_repr::analyse`] end to end and checks it agrees with the steps.
//!
//! `cargo bench -p flypipe-repr --bench repr`; `FLYPIPE_BENCH_T` / `FLYPIPE_BENCH_C` pick other
//! sizes. Synthetic states: each neuron follows a sinusoid (frequency and phase from its class and
//! a seeded draw) along a fixed channel direction, plus uniform noise in every channel.

use flypipe_repr::rng::SplitMix64;
use flypipe_repr::{analyse, normalise, order, pca, sampling, Params};
use std::time::Instant;

/// super_class counts of FAFB v783 (shared/notes/flywire.md).
const V783: [(&str, usize); 9] = [
    ("optic", 77_505),
    ("central", 32_384),
    ("sensory", 16_934),
    ("visual_projection", 8_057),
    ("ascending", 2_362),
    ("descending", 1_303),
    ("visual_centrifugal", 524),
    ("motor", 106),
    ("endocrine", 80),
];

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn vm_hwm_mib() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|k| k.parse::<f64>().ok())
        .map_or(f64::NAN, |k| k / 1024.0)
}

fn main() -> anyhow::Result<()> {
    let n: usize = V783.iter().map(|x| x.1).sum();
    let t = env_usize("FLYPIPE_BENCH_T", 340);
    let c = env_usize("FLYPIPE_BENCH_C", 32);
    println!("N = {n}, C = {c}, T = {t}: {:.2} GB of f32 states", (t * n * c * 4) as f64 / 1e9);

    let t0 = Instant::now();
    let mut labels: Vec<&str> = V783.iter().flat_map(|&(k, m)| std::iter::repeat_n(k, m)).collect();
    let mut rng = SplitMix64::new(1);
    for i in (1..labels.len()).rev() {
        labels.swap(i, rng.below(i as u64 + 1) as usize);
    }
    let class_of = |l: &str| V783.iter().position(|x| x.0 == l).unwrap();
    // Per neuron: cycles per episode (1 to 4, class-dependent) and phase.
    let (freq, phase): (Vec<f64>, Vec<f64>) = labels
        .iter()
        .map(|l| (1.0 + (class_of(l) % 4) as f64 + 0.5 * rng.uniform(), std::f64::consts::TAU * rng.uniform()))
        .unzip();
    let dir: Vec<f64> = {
        let raw: Vec<f64> = (0..c).map(|k| 1.0 + k as f64 / c as f64).collect();
        let norm = raw.iter().map(|x| x * x).sum::<f64>().sqrt();
        raw.iter().map(|x| x / norm).collect()
    };
    let mut states = Vec::with_capacity(t * n * c);
    for step in 0..t {
        let s = step as f64 / t as f64;
        for i in 0..n {
            let a = (std::f64::consts::TAU * freq[i] * s + phase[i]).sin();
            states.extend(dir.iter().map(|w| (a * w + 0.3 * (2.0 * rng.uniform() - 1.0)) as f32));
        }
    }
    println!("generate (not part of the analysis): {:.1} s", t0.elapsed().as_secs_f64());

    let params = Params::default();
    let t_all = Instant::now();
    let t1 = Instant::now();
    let fit = pca::fit(&states, t * n, c)?;
    let fit_s = t1.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let mut intensity = fit.project(&states);
    let project_s = t1.elapsed().as_secs_f64();
    println!(
        "PCA: fit {fit_s:.2} s + project {project_s:.2} s = {:.2} s (explained variance {:.4})",
        fit_s + project_s,
        fit.explained_variance_ratio
    );
    let t1 = Instant::now();
    normalise::clip_min_max(&mut intensity, params.clip_low, params.clip_high)?;
    println!("normalise (percentiles + clip + min-max): {:.2} s", t1.elapsed().as_secs_f64());

    let t1 = Instant::now();
    let sample = sampling::stratified(&labels, &params.caps, params.default_cap, params.seed);
    let sampling_s = t1.elapsed().as_secs_f64();
    println!("sampling: {:.3} s ({} neurons kept)", sampling_s, sample.iter().map(|s| s.indices.len()).sum::<usize>());
    let t1 = Instant::now();
    let mut neurons = Vec::new();
    for class in &sample {
        let tc = Instant::now();
        let m = class.indices.len();
        let mut series = Vec::with_capacity(m * t);
        for &i in &class.indices {
            series.extend((0..t).map(|step| intensity[step * n + i]));
        }
        let perm = order::spectral_order(&series, m, t, params.beta, params.similarity)?;
        neurons.extend(perm.into_iter().map(|p| class.indices[p]));
        println!("  order {:<19} {m:>5} of {:>6}: {:.2} s", class.name, class.total, tc.elapsed().as_secs_f64());
    }
    let ordering_s = t1.elapsed().as_secs_f64();
    println!("ordering: {ordering_s:.2} s; sampling + ordering: {:.2} s", sampling_s + ordering_s);
    println!("all steps: {:.1} s", t_all.elapsed().as_secs_f64());

    let t1 = Instant::now();
    let a = analyse(&states, t, n, c, &labels, &params)?;
    println!("analyse end to end: {:.1} s", t1.elapsed().as_secs_f64());
    assert_eq!(a.intensity, intensity, "analyse's intensity differs from the steps'");
    assert_eq!(a.neurons, neurons, "analyse's order differs from the steps'");
    println!("peak RSS: {:.0} MiB", vm_hwm_mib());
    Ok(())
}
