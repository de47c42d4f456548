//! The whole analysis: structure of the result, determinism, errors, parameters.

mod common;

use common::noise;
use flypipe_repr::rng::SplitMix64;
use flypipe_repr::{analyse, Analysis, Params, Similarity};

const T: usize = 60;
const C: usize = 4;

/// States of `n` neurons: a class-dependent sinusoid along a fixed channel direction plus noise;
/// labels cycle through a few classes (optic the largest, one unlisted, one empty).
fn episode(n: usize, seed: u64) -> (Vec<f32>, Vec<String>) {
    let names = ["optic", "optic", "optic", "central", "motor", "extra_class", ""];
    let labels: Vec<String> = (0..n).map(|i| names[(i * 7 + i / 3) % names.len()].to_string()).collect();
    let mut rng = SplitMix64::new(seed);
    let ph: Vec<f64> = (0..n).map(|_| std::f64::consts::TAU * rng.uniform()).collect();
    let mut x = Vec::with_capacity(T * n * C);
    for t in 0..T {
        for p in &ph {
            let a = (std::f64::consts::TAU * 2.0 * t as f64 / T as f64 + p).sin();
            for k in 0..C {
                x.push((a * (1.0 + k as f64) + 0.2 * noise(&mut rng)) as f32);
            }
        }
    }
    (x, labels)
}

fn bytes(a: &Analysis) -> Vec<u8> {
    let mut b = Vec::new();
    a.intensity.iter().for_each(|v| b.extend(v.to_le_bytes()));
    a.neurons.iter().for_each(|v| b.extend(v.to_le_bytes()));
    for c in &a.classes {
        b.extend(c.name.as_bytes());
        b.extend(c.start.to_le_bytes());
        b.extend(c.len.to_le_bytes());
        b.extend(c.total.to_le_bytes());
    }
    b.extend(a.explained_variance.to_le_bytes());
    b.extend(a.clip.low.to_le_bytes());
    b.extend(a.clip.high.to_le_bytes());
    b
}

#[test]
fn result_structure() {
    let n = 700;
    let (x, labels) = episode(n, 1);
    let mut p = Params::default();
    p.caps.insert("optic".into(), 150);
    let a = analyse(&x, T, n, C, &labels, &p).unwrap();
    assert_eq!((a.t, a.n, a.intensity.len()), (T, n, T * n));
    assert!(a.intensity.iter().all(|v| (0.0..=1.0).contains(v)));
    assert!(a.explained_variance > 0.9, "{}", a.explained_variance);
    let names: Vec<&str> = a.classes.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["optic", "central", "motor", "(none)", "extra_class"]);
    let mut next = 0;
    for c in &a.classes {
        assert_eq!(c.start, next);
        next += c.len;
        let want = c.total.min(match c.name.as_str() {
            "optic" => 150,
            "central" => 400,
            "motor" => 100,
            _ => 120,
        });
        assert_eq!(c.len, want, "{}", c.name);
        for &i in &a.neurons[c.start..c.start + c.len] {
            assert_eq!(flypipe_repr::sampling::class_name(&labels[i]), c.name);
        }
    }
    assert_eq!(next, a.neurons.len());
    let mut seen = a.neurons.clone();
    seen.sort_unstable();
    seen.dedup();
    assert_eq!(seen.len(), a.neurons.len(), "a neuron appears twice");
}

#[test]
fn ordering_follows_the_planted_phase() {
    // One class; the phase of each neuron's sinusoid is planted, spanning 0.9 pi.
    let n = 200;
    let perm = common::shuffled(n, 8);
    let mut x = Vec::with_capacity(T * n * C);
    for t in 0..T {
        for &p in &perm {
            let a = (std::f64::consts::TAU * 2.0 * t as f64 / T as f64 + 0.9 * std::f64::consts::PI * p as f64 / n as f64).sin();
            x.extend((0..C).map(|k| (a * (1.0 + k as f64)) as f32));
        }
    }
    let labels = vec!["central"; n];
    let a = analyse(&x, T, n, C, &labels, &Params::default()).unwrap();
    assert_eq!(a.neurons.len(), n.min(400));
    let latent: Vec<f64> = a.neurons.iter().map(|&i| perm[i] as f64).collect();
    let display: Vec<f64> = (0..latent.len()).map(|i| i as f64).collect();
    let r = common::spearman(&display, &latent);
    assert!(r.abs() > 0.95, "rho = {r}");
}

#[test]
fn deterministic_bytes() {
    let n = 500;
    let (x, labels) = episode(n, 2);
    for similarity in [Similarity::Literal, Similarity::Affinity] {
        let p = Params { similarity, ..Params::default() };
        let a = analyse(&x, T, n, C, &labels, &p).unwrap();
        let b = analyse(&x, T, n, C, &labels, &p).unwrap();
        assert_eq!(bytes(&a), bytes(&b));
    }
    // The seed changes the sample of a capped class, nothing else.
    let mut p = Params::default();
    p.caps.insert("optic".into(), 50);
    let a = analyse(&x, T, n, C, &labels, &p).unwrap();
    p.seed = 1;
    let b = analyse(&x, T, n, C, &labels, &p).unwrap();
    assert_eq!(a.intensity, b.intensity);
    assert_ne!(a.neurons[..50], b.neurons[..50]);
    assert_eq!(a.neurons[50..], b.neurons[50..]);
}

#[test]
fn errors_name_the_field() {
    let (x, labels) = episode(20, 3);
    let p = Params::default();
    let msg = |r: anyhow::Result<Analysis>| r.unwrap_err().to_string();
    let e = msg(analyse(&x[1..], T, 20, C, &labels, &p));
    assert!(e.starts_with("states:") && e.contains(&format!("{}", T * 20 * C - 1)), "{e}");
    let e = msg(analyse(&x, T, 20, C, &labels[1..], &p));
    assert!(e.starts_with("super_class:") && e.contains("19"), "{e}");
    let e = msg(analyse(&x, 0, 20, C, &labels, &p));
    assert!(e.contains("t, n and c must be > 0"), "{e}");
    let e = msg(analyse(&x, T, 20, C, &labels, &Params { beta: 1.5, ..p.clone() }));
    assert!(e.starts_with("params.beta:"), "{e}");
    let e = msg(analyse(&x, T, 20, C, &labels, &Params { clip_low: 96.0, ..p.clone() }));
    assert!(e.starts_with("params.clip_low:"), "{e}");
    let e = msg(analyse(&x, T, 20, C, &labels, &Params { clip_high: f64::NAN, ..p.clone() }));
    assert!(e.starts_with("params.clip_high:"), "{e}");
    let mut typo = p.clone();
    typo.caps.insert("visual-projection".into(), 10);
    let e = msg(analyse(&x, T, 20, C, &labels, &typo));
    assert!(e.starts_with("params.caps:") && e.contains("visual-projection"), "{e}");
    // A cap for a label present in the data, outside the paper's nine, is fine.
    let mut extra = p.clone();
    extra.caps.insert("extra_class".into(), 1);
    assert!(analyse(&x, T, 20, C, &labels, &extra).is_ok());
}

#[test]
fn params_serde() {
    let d = Params::default();
    assert_eq!((d.clip_low, d.clip_high, d.beta, d.seed, d.default_cap), (5.0, 95.0, 0.7, 0, 120));
    assert_eq!(d.similarity, Similarity::Literal);
    let json = serde_json::to_string(&d).unwrap();
    assert_eq!(serde_json::from_str::<Params>(&json).unwrap(), d);
    let partial: Params = serde_json::from_str(r#"{"beta": 0.5, "similarity": "affinity"}"#).unwrap();
    assert_eq!(partial, Params { beta: 0.5, similarity: Similarity::Affinity, ..Params::default() });
    let e = serde_json::from_str::<Params>(r#"{"betta": 0.5}"#).unwrap_err().to_string();
    assert!(e.contains("unknown field `betta`"), "{e}");
    let e = serde_json::from_str::<Params>(r#"{"similarity": "cosine"}"#).unwrap_err().to_string();
    assert!(e.contains("unknown variant `cosine`"), "{e}");
}

#[test]
fn a_class_of_1500_neurons_over_200_steps_runs() {
    let (t, n, c) = (200, 1500, 2);
    let mut rng = SplitMix64::new(4);
    let x: Vec<f32> = (0..t * n * c).map(|_| noise(&mut rng) as f32).collect();
    let labels = vec!["optic"; n];
    let start = std::time::Instant::now();
    let a = analyse(&x, t, n, c, &labels, &Params::default()).unwrap();
    eprintln!("analyse, one class of 1500 x 200 steps: {:.2} s", start.elapsed().as_secs_f64());
    assert_eq!(a.neurons.len(), 1500);
    assert_eq!(a.classes.len(), 1);
}
