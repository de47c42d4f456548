//! PCA over the channel dimension: `samples x C` values -> one value per sample (paper App. E,
//! "compress these features into a single-channel signal via PCA along the channel dimension").
//!
//! Every `(t, n)` is one sample of dimension `C`; the fit uses all `T * N` of them.
//! - Centring: the per-channel mean, summed in f64 in sample order.
//! - Covariance: `C x C`, `sum_s (x_s - mean)(x_s - mean)^T / samples`, accumulated in f64 in a
//!   fixed order: blocks of [`BLOCK`] consecutive samples, each block's sum added to the total in
//!   block order; inside a block, four samples at a time (`(p0 + p1) + (p2 + p3)` of their
//!   products added to the running sum), the last `< 4` samples one by one. Plain scalar f64
//!   arithmetic (no FMA contraction, no threads), so the sum is the same on every x86-64 CPU.
//! - Component: the eigenvector of the largest eigenvalue (faer, [`crate::eigen::symmetric`]),
//!   its sign fixed by [`crate::eigen::fix_sign`]: the loading of largest magnitude is positive.
//!   The rule anchors the loading, not the scores, so negating every input value negates every
//!   score (the covariance, and with it the component, is unchanged).
//! - Explained-variance ratio: top eigenvalue / trace of the covariance; 0 when the trace is 0
//!   (constant input, where every score is 0).

use crate::eigen;
use anyhow::{bail, ensure, Result};

/// Samples per block of the covariance sum (fixed: part of the summation order).
pub const BLOCK: usize = 4096;

/// A fitted one-component PCA.
#[derive(Debug, Clone, PartialEq)]
pub struct Pca {
    /// Per-channel mean (length C).
    pub mean: Vec<f64>,
    /// Unit-norm top principal axis (length C), sign fixed by [`crate::eigen::fix_sign`].
    pub component: Vec<f64>,
    /// Variance along `component` / total variance, in [0, 1].
    pub explained_variance_ratio: f64,
}

/// Fits the top component to `states` (`samples x c`, row-major, sample after sample).
/// Errors name the argument: a length that is not `samples * c`, `c == 0`, no samples, or a value
/// that is not finite (with its sample and channel).
pub fn fit(states: &[f32], samples: usize, c: usize) -> Result<Pca> {
    ensure!(c > 0, "states: channel count c must be > 0");
    ensure!(samples > 0, "states: need at least one sample (t * n > 0)");
    ensure!(
        Some(states.len()) == samples.checked_mul(c),
        "states: length {} != samples * c = {samples} * {c}",
        states.len()
    );
    let mut mean = vec![0.0f64; c];
    for (s, row) in states.chunks_exact(c).enumerate() {
        for (k, (m, &x)) in mean.iter_mut().zip(row).enumerate() {
            if !x.is_finite() {
                bail!("states: value {x} at sample {s}, channel {k} is not finite");
            }
            *m += x as f64;
        }
    }
    for m in &mut mean {
        *m /= samples as f64;
    }

    // Lower triangle, row-major c x c: cov[i * c + j] for j <= i.
    let mut cov = vec![0.0f64; c * c];
    let mut block = vec![0.0f64; c * c];
    let mut d = vec![0.0f64; 4 * c];
    for chunk in states.chunks(BLOCK * c) {
        block.fill(0.0);
        let mut quads = chunk.chunks_exact(4 * c);
        for quad in &mut quads {
            for ((dk, &x), m) in d.iter_mut().zip(quad).zip(mean.iter().cycle()) {
                *dk = x as f64 - m;
            }
            let (d0, rest) = d.split_at(c);
            let (d1, rest) = rest.split_at(c);
            let (d2, d3) = rest.split_at(c);
            for i in 0..c {
                let (a0, a1, a2, a3) = (d0[i], d1[i], d2[i], d3[i]);
                let row = &mut block[i * c..i * c + i + 1];
                for ((((b, &b0), &b1), &b2), &b3) in row.iter_mut().zip(d0).zip(d1).zip(d2).zip(d3) {
                    *b += (a0 * b0 + a1 * b1) + (a2 * b2 + a3 * b3);
                }
            }
        }
        for row in quads.remainder().chunks_exact(c) {
            for ((dk, &x), m) in d.iter_mut().zip(row).zip(&mean) {
                *dk = x as f64 - m;
            }
            for i in 0..c {
                let di = d[i];
                for (b, &dj) in block[i * c..i * c + i + 1].iter_mut().zip(&d[..=i]) {
                    *b += di * dj;
                }
            }
        }
        for (t, b) in cov.iter_mut().zip(&block) {
            *t += b;
        }
    }
    for i in 0..c {
        for j in 0..=i {
            let v = cov[i * c + j] / samples as f64;
            cov[i * c + j] = v;
            cov[j * c + i] = v;
        }
    }

    let (values, vectors) = eigen::symmetric(&cov, c)?;
    let mut component = eigen::column(&vectors, c - 1);
    eigen::fix_sign(&mut component);
    let trace: f64 = (0..c).map(|i| cov[i * c + i]).sum();
    let explained_variance_ratio = if trace > 0.0 { (values[c - 1] / trace).clamp(0.0, 1.0) } else { 0.0 };
    Ok(Pca { mean, component, explained_variance_ratio })
}

impl Pca {
    /// Scores of `states` (`samples x C`, row-major): `(x_s - mean) . component` in f64, stored
    /// as f32, one per sample in input order.
    pub fn project(&self, states: &[f32]) -> Vec<f32> {
        let c = self.mean.len();
        assert_eq!(states.len() % c, 0, "project: length is not a multiple of C");
        states
            .chunks_exact(c)
            .map(|row| {
                let mut y = 0.0f64;
                for ((&x, m), u) in row.iter().zip(&self.mean).zip(&self.component) {
                    y += (x as f64 - m) * u;
                }
                y as f32
            })
            .collect()
    }
}

/// [`fit`] then [`Pca::project`]: the scores (length `samples`) and the fitted PCA.
pub fn reduce(states: &[f32], samples: usize, c: usize) -> Result<(Vec<f32>, Pca)> {
    let pca = fit(states, samples, c)?;
    Ok((pca.project(states), pca))
}
