//! Spectral sequencing of the neurons of one class (paper App. E, "Spectral sequencing for
//! neuron ordering").
//!
//! `x_i` is neuron `i`'s time series (length `T`). The similarity is
//! `S_ij = beta cos(x_i, x_j) + (1 - beta) e_ij`, where `e_ij` is
//! - [`Similarity::Literal`] (default): `d_ij`, the paper's formula as written, with
//!   `d_ij = ||x_i - x_j|| / max_kl ||x_k - x_l||` the normalised Euclidean distance in [0, 1].
//!   Adding a distance to a similarity rewards dissimilar pairs, so this is arguably a typo;
//! - [`Similarity::Affinity`]: `1 - d_ij`, the reading in which both terms grow with similarity.
//!
//! Then, on the whole matrix (the diagonal included, as the formula gives it):
//! - `S` is clamped to `>= 0` (cosine can be negative);
//! - a zero vector has cosine 0 with everything (itself included); if all series are equal the
//!   maximum distance is 0 and every `d_ij` is 0;
//! - `D_ii = sum_j S_ij`, `L = I - D^-1/2 S D^-1/2`, with `D^-1/2_ii = 0` where `D_ii = 0` (such a
//!   neuron is isolated: its row of `L` is the unit row);
//! - eigendecomposition of `L` ([`crate::eigen::symmetric`], eigenvalues ascending); the Fiedler
//!   vector `v_1` belongs to the second smallest eigenvalue, its sign fixed by
//!   [`crate::eigen::fix_sign`] (largest `|entry|` positive, ties to the lowest index);
//! - the order is the stable ascending argsort of `v_1` (equal entries keep index order).
//!
//! A class of one or two neurons keeps its input order. Sums are in f64 in a fixed order.
//!
//! What the two readings do (tests/order.rs, beta = 0.7, 200 steps): neurons whose time courses
//! differ in phase (shifted sinusoids) are put in phase order by both (|Spearman rho| = 1.00),
//! since the cosine term dominates. Neurons with one time course at different magnitudes
//! (cosine 1 for every pair) defeat `Literal`: |rho| = 0.02, its Fiedler vector alternates in
//! sign along the magnitude order and display neighbours end up further apart than in a random
//! order; `Affinity` recovers that order exactly. For one event per neuron at planted times,
//! `Literal` gives |rho| = 0.85 and `Affinity` 0.97.

use crate::eigen;
use anyhow::{ensure, Result};
use serde::{Deserialize, Serialize};

/// The second term of the similarity (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Similarity {
    /// `beta cos + (1 - beta) d`: the paper's formula as written (default).
    #[default]
    Literal,
    /// `beta cos + (1 - beta) (1 - d)`: distance turned into an affinity.
    Affinity,
}

/// The clamped similarity matrix `S` (`m x m`, row-major, symmetric) of `m` series of length
/// `len` stored one after another in `series`.
pub fn similarity(series: &[f32], m: usize, len: usize, beta: f64, kind: Similarity) -> Vec<f64> {
    assert_eq!(series.len(), m * len, "similarity: series is not m x len");
    let x: Vec<f64> = series.iter().map(|&v| v as f64).collect();
    let row = |i: usize| &x[i * len..(i + 1) * len];
    let norm: Vec<f64> = (0..m).map(|i| row(i).iter().map(|v| v * v).sum::<f64>().sqrt()).collect();
    let mut cos = vec![0.0f64; m * m];
    let mut dist = vec![0.0f64; m * m];
    let mut max_dist = 0.0f64;
    for i in 0..m {
        if norm[i] > 0.0 {
            cos[i * m + i] = 1.0;
        }
        let xi = row(i);
        for j in i + 1..m {
            let (mut dot, mut sq) = (0.0f64, 0.0f64);
            for (a, b) in xi.iter().zip(row(j)) {
                dot += a * b;
                sq += (a - b) * (a - b);
            }
            let c = if norm[i] > 0.0 && norm[j] > 0.0 { (dot / (norm[i] * norm[j])).clamp(-1.0, 1.0) } else { 0.0 };
            let d = sq.sqrt();
            max_dist = max_dist.max(d);
            cos[i * m + j] = c;
            cos[j * m + i] = c;
            dist[i * m + j] = d;
            dist[j * m + i] = d;
        }
    }
    cos.iter()
        .zip(&dist)
        .map(|(&c, &d)| {
            let d = if max_dist > 0.0 { d / max_dist } else { 0.0 };
            let e = match kind {
                Similarity::Literal => d,
                Similarity::Affinity => 1.0 - d,
            };
            (beta * c + (1.0 - beta) * e).max(0.0)
        })
        .collect()
}

/// The Fiedler vector (second smallest eigenvalue of `L = I - D^-1/2 S D^-1/2`) of the
/// non-negative symmetric `m x m` similarity `s`, sign fixed; `m >= 2`. Also returns its
/// eigenvalue `lambda_1`.
pub fn fiedler(s: &[f64], m: usize) -> Result<(f64, Vec<f64>)> {
    ensure!(m >= 2, "fiedler: need at least 2 neurons, got {m}");
    assert_eq!(s.len(), m * m, "fiedler: s is not m x m");
    let r: Vec<f64> = (0..m)
        .map(|i| {
            let deg: f64 = s[i * m..(i + 1) * m].iter().sum();
            if deg > 0.0 {
                1.0 / deg.sqrt()
            } else {
                0.0
            }
        })
        .collect();
    let mut l = vec![0.0f64; m * m];
    for i in 0..m {
        for j in 0..m {
            l[i * m + j] = if i == j { 1.0 } else { 0.0 } - r[i] * s[i * m + j] * r[j];
        }
    }
    let (values, vectors) = eigen::symmetric(&l, m)?;
    let mut v = eigen::column(&vectors, 1);
    eigen::fix_sign(&mut v);
    Ok((values[1], v))
}

/// Stable ascending argsort: positions of `v` from smallest to largest value, equal values in
/// index order (total order of f64).
pub fn argsort(v: &[f64]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    idx
}

/// The display order of `m` series (length `len` each, stored one after another): a
/// permutation of `0..m`, the argsort of the Fiedler vector; the identity for `m <= 2`.
pub fn spectral_order(series: &[f32], m: usize, len: usize, beta: f64, kind: Similarity) -> Result<Vec<usize>> {
    if m <= 2 {
        return Ok((0..m).collect());
    }
    let s = similarity(series, m, len, beta, kind);
    let (_, v) = fiedler(&s, m)?;
    Ok(argsort(&v))
}
