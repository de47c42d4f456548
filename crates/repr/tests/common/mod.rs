//! Helpers shared by the integration tests.
#![allow(dead_code)]

use flypipe_repr::rng::SplitMix64;

/// Spearman rank correlation of two equally long vectors without ties.
pub fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let rank = |v: &[f64]| {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
        let mut r = vec![0.0; v.len()];
        for (k, &i) in idx.iter().enumerate() {
            r[i] = k as f64;
        }
        r
    };
    let (ra, rb) = (rank(a), rank(b));
    let mid = (a.len() as f64 - 1.0) / 2.0;
    let cov: f64 = ra.iter().zip(&rb).map(|(x, y)| (x - mid) * (y - mid)).sum();
    let var: f64 = ra.iter().map(|x| (x - mid) * (x - mid)).sum();
    cov / var
}

/// A seeded random permutation of `0..n`.
pub fn shuffled(n: usize, seed: u64) -> Vec<usize> {
    let mut rng = SplitMix64::new(seed);
    let mut p: Vec<usize> = (0..n).collect();
    for i in (1..n).rev() {
        p.swap(i, rng.below(i as u64 + 1) as usize);
    }
    p
}

/// Uniform in [-1, 1).
pub fn noise(rng: &mut SplitMix64) -> f64 {
    2.0 * rng.uniform() - 1.0
}
