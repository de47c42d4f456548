//! Spectral sequencing: planted orders under both similarity readings, what the paper's literal
//! formula does when neurons differ in magnitude, degenerate inputs, size.

mod common;

use common::{shuffled, spearman};
use flypipe_repr::order::{argsort, fiedler, similarity, spectral_order, Similarity};
use std::f64::consts::{PI, TAU};

const BETA: f64 = 0.7;
const LEN: usize = 200;

/// `m` neurons in a shuffled order, neuron `k` at latent position `pos[k] / (m - 1)` in [0, 1],
/// series `f(position, step)`. Returns the series and the latent positions.
fn planted(m: usize, seed: u64, f: impl Fn(f64, usize) -> f64) -> (Vec<f32>, Vec<f64>) {
    let pos: Vec<f64> = shuffled(m, seed).into_iter().map(|p| p as f64 / (m - 1) as f64).collect();
    let f = &f;
    let series = pos.iter().flat_map(|&p| (0..LEN).map(move |t| f(p, t) as f32)).collect();
    (series, pos)
}

/// Spearman correlation between display position and latent position.
fn rho(series: &[f32], pos: &[f64], kind: Similarity) -> f64 {
    let m = pos.len();
    let ord = spectral_order(series, m, LEN, BETA, kind).unwrap();
    let mut sorted: Vec<usize> = ord.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, (0..m).collect::<Vec<_>>(), "not a permutation");
    let latent: Vec<f64> = ord.iter().map(|&k| pos[k]).collect();
    let display: Vec<f64> = (0..m).map(|i| i as f64).collect();
    spearman(&display, &latent)
}

fn phase(t: usize) -> f64 {
    TAU * 3.0 * t as f64 / LEN as f64
}

#[test]
fn shifted_sinusoids_recovered_by_both_readings() {
    // Phase shift 0.9 pi * position: a 1-D (not circular) family.
    let zero_mean = |p: f64, t: usize| (phase(t) + 0.9 * PI * p).sin();
    let unit = |p: f64, t: usize| 0.5 + 0.5 * (phase(t) + 0.9 * PI * p).sin();
    for m in [60, 300] {
        for (name, f) in [("zero-mean", &zero_mean as &dyn Fn(f64, usize) -> f64), ("in [0, 1]", &unit)] {
            let (series, pos) = planted(m, 3, f);
            for kind in [Similarity::Literal, Similarity::Affinity] {
                let r = rho(&series, &pos, kind);
                assert!(r.abs() > 0.95, "{name}, m = {m}, {kind:?}: rho = {r}");
            }
        }
    }
}

#[test]
fn event_onsets_affinity_recovers_literal_is_worse() {
    // One Gaussian bump per neuron, its time planted. Measured: Literal rho ~0.85, Affinity ~0.97.
    let bump = |p: f64, t: usize| (-(t as f64 - (20.0 + 160.0 * p)).powi(2) / 200.0).exp();
    let (series, pos) = planted(120, 4, bump);
    let lit = rho(&series, &pos, Similarity::Literal).abs();
    let aff = rho(&series, &pos, Similarity::Affinity).abs();
    assert!(aff > 0.95, "affinity rho = {aff}");
    assert!(lit < aff, "literal {lit} >= affinity {aff}");
}

#[test]
fn magnitude_differences_defeat_the_literal_formula() {
    // Same time course, planted amplitude: cosine is 1 for every pair, so only the distance term
    // varies. Literal adds d (far pairs more similar): no order is recovered, and the Fiedler
    // vector alternates in sign along the true order (measured: at all 119 neighbour pairs;
    // lambda_1 > 1, a near-bipartite split that puts neighbours apart). Affinity adds 1 - d and
    // recovers the order exactly.
    let m = 120;
    let amp = |p: f64, t: usize| (0.1 + 0.9 * p) * (1.0 + phase(t).sin());
    let (series, pos) = planted(m, 5, amp);
    let aff = rho(&series, &pos, Similarity::Affinity);
    assert!(aff.abs() > 0.999, "affinity rho = {aff}");
    let lit = rho(&series, &pos, Similarity::Literal);
    assert!(lit.abs() < 0.3, "literal rho = {lit}");

    let s = similarity(&series, m, LEN, BETA, Similarity::Literal);
    let (lambda1, v) = fiedler(&s, m).unwrap();
    assert!(lambda1 > 1.0, "lambda_1 = {lambda1}"); // measured 1.00001
    let by_pos = argsort(&pos);
    let flips = by_pos.windows(2).filter(|w| v[w[0]] * v[w[1]] < 0.0).count();
    assert!(flips as f64 > 0.9 * (m - 1) as f64, "{flips} of {} neighbours change sign", m - 1);
    // Display neighbours are far apart in the latent order: measured mean gap 0.44 of the range,
    // worse than a random order's 1/3 (a perfect order has 1/(m-1)).
    let ord = argsort(&v);
    let gap: f64 = ord.windows(2).map(|w| (pos[w[0]] - pos[w[1]]).abs()).sum::<f64>() / (m - 1) as f64;
    assert!(gap > 0.35, "mean latent gap between display neighbours = {gap}");
}

#[test]
fn similarity_matrix_values() {
    // x0 = (1, 0), x1 = (0, 1), x2 = (-1, 0), x3 = 0.
    let series = [1.0f32, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0];
    let max = 2.0f64; // ||x0 - x2||
    let lit = similarity(&series, 4, 2, BETA, Similarity::Literal);
    let aff = similarity(&series, 4, 2, BETA, Similarity::Affinity);
    let d01 = 2f64.sqrt() / max;
    assert!((lit[1] - 0.3 * d01).abs() < 1e-12); // cos 0
    assert!((aff[1] - 0.3 * (1.0 - d01)).abs() < 1e-12);
    assert!((lit[2] - 0.0).abs() < 1e-12); // 0.7 * -1 + 0.3 * 1 < 0: clamped
    assert_eq!(aff[2], 0.0); // 0.7 * -1 + 0.3 * 0, clamped
    assert!((lit[0] - 0.7).abs() < 1e-12 && (aff[0] - 1.0).abs() < 1e-12); // diagonal
    // The zero vector: cosine 0 with everything, itself included.
    assert!((lit[3 * 4 + 3] - 0.0).abs() < 1e-12);
    assert!((lit[3] - 0.3 * 0.5).abs() < 1e-12);
    for i in 0..4 {
        for j in 0..4 {
            assert_eq!(lit[i * 4 + j], lit[j * 4 + i]);
            assert!(lit[i * 4 + j] >= 0.0 && aff[i * 4 + j] >= 0.0);
        }
    }
}

#[test]
fn zero_vectors_and_isolated_neurons_give_finite_orders() {
    // beta = 1 (cosine only): the zero series has a zero row, D_ii = 0.
    let mut series = vec![0.0f32; 6 * LEN];
    for k in 1..6 {
        for t in 0..LEN {
            series[k * LEN + t] = (phase(t) + 0.3 * k as f64).sin() as f32;
        }
    }
    for (beta, kind) in [(1.0, Similarity::Literal), (BETA, Similarity::Literal), (BETA, Similarity::Affinity)] {
        let s = similarity(&series, 6, LEN, beta, kind);
        let (l1, v) = fiedler(&s, 6).unwrap();
        assert!(l1.is_finite() && v.iter().all(|x| x.is_finite()), "{kind:?} beta {beta}");
        let ord = spectral_order(&series, 6, LEN, beta, kind).unwrap();
        let mut sorted = ord.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..6).collect::<Vec<_>>());
    }
    // All series equal: max distance 0, no NaN.
    let same = vec![1.0f32; 4 * LEN];
    let s = similarity(&same, 4, LEN, BETA, Similarity::Literal);
    assert!(s.iter().all(|x| (x - 0.7).abs() < 1e-12));
    assert!(fiedler(&s, 4).unwrap().1.iter().all(|x| x.is_finite()));
}

#[test]
fn fiedler_sign_and_argsort_ties() {
    let (series, _) = planted(40, 6, |p, t| (phase(t) + 0.9 * PI * p).sin());
    let s = similarity(&series, 40, LEN, BETA, Similarity::Affinity);
    let (_, v) = fiedler(&s, 40).unwrap();
    let big = (0..40).fold(0, |b, i| if v[i].abs() > v[b].abs() { i } else { b });
    assert!(v[big] > 0.0);
    assert_eq!(argsort(&[0.5, -1.0, 0.5, -1.0, 0.0]), vec![1, 3, 4, 0, 2]);
}

#[test]
fn tiny_classes_keep_their_order() {
    assert_eq!(spectral_order(&[], 0, LEN, BETA, Similarity::Literal).unwrap(), Vec::<usize>::new());
    assert_eq!(spectral_order(&[1.0; LEN], 1, LEN, BETA, Similarity::Literal).unwrap(), vec![0]);
    assert_eq!(spectral_order(&[1.0; 2 * LEN], 2, LEN, BETA, Similarity::Literal).unwrap(), vec![0, 1]);
    assert!(fiedler(&[1.0], 1).is_err());
}

#[test]
fn a_class_of_1500_neurons_runs() {
    let m = 1500;
    let start = std::time::Instant::now();
    let (series, pos) = planted(m, 7, |p, t| 0.5 + 0.5 * (phase(t) + 0.9 * PI * p).sin());
    let r = rho(&series, &pos, Similarity::Literal);
    eprintln!("1500 neurons x {LEN} steps: rho = {r:.4}, {:.2} s", start.elapsed().as_secs_f64());
    assert!(r.abs() > 0.95, "rho = {r}");
}
