//! How far the expert's action is a function of what the student sees: the spread of expert
//! actions among near-identical observations.
//!
//! For `queries` steps drawn at random (seeded) from the candidate rows `from`, the `k` nearest steps of OTHER episodes in the
//! observation space (each column standardised over the data set; the columns in `ignore` left
//! out) are found, and the mean squared distance between the query's expert action and theirs
//! is divided by the mean squared distance between two random steps' actions (twice the total
//! variance). 0: near-identical observations always get the same action (the teacher is a
//! function of the observation); 1: the neighbours' actions are no closer than random ones.

use crate::Steps;
use std::ops::Range;

/// The result, per action block and over all dimensions.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Ambiguity {
    /// Over every action dimension.
    pub all: f64,
    /// Per block of `blocks` (name, value).
    pub blocks: Vec<(String, f64)>,
    /// Mean squared distance (standardised) from a query to its neighbours' observations.
    pub neighbour_obs_distance: f64,
}

/// The ambiguity of `s` (module docs); `blocks` names the action blocks (sizes add up to
/// `act_dim`). Deterministic for a seed.
#[allow(clippy::too_many_arguments)]
pub fn teacher_ambiguity(s: &Steps, obs_dim: usize, act_dim: usize, blocks: &[(String, usize)], ignore: Range<usize>, from: &[usize], queries: usize, k: usize, seed: u64) -> Ambiguity {
    let n = s.len();
    let cols: Vec<usize> = (0..obs_dim).filter(|c| !ignore.contains(c)).collect();
    // Standardise the kept columns.
    let mut mean = vec![0f64; obs_dim];
    let mut var = vec![0f64; obs_dim];
    for r in 0..n {
        for &c in &cols {
            mean[c] += s.obs[r * obs_dim + c] as f64;
        }
    }
    mean.iter_mut().for_each(|m| *m /= n.max(1) as f64);
    for r in 0..n {
        for &c in &cols {
            var[c] += (s.obs[r * obs_dim + c] as f64 - mean[c]).powi(2);
        }
    }
    let inv: Vec<f64> = var.iter().map(|v| 1.0 / (v / n.max(1) as f64).sqrt().max(1e-6)).collect();
    let z: Vec<f32> = (0..n).flat_map(|r| cols.iter().map(move |&c| (r, c))).map(|(r, c)| ((s.obs[r * obs_dim + c] as f64 - mean[c]) * inv[c]) as f32).collect();
    let w = cols.len();
    // Action variance per dimension (the random-pair reference is twice it).
    let mut am = vec![0f64; act_dim];
    for r in 0..n {
        for d in 0..act_dim {
            am[d] += s.expert_mean[r * act_dim + d] as f64;
        }
    }
    am.iter_mut().for_each(|m| *m /= n.max(1) as f64);
    let mut av = vec![0f64; act_dim];
    for r in 0..n {
        for d in 0..act_dim {
            av[d] += (s.expert_mean[r * act_dim + d] as f64 - am[d]).powi(2);
        }
    }
    av.iter_mut().for_each(|v| *v /= n.max(1) as f64);
    // Queries: a SplitMix64 stream.
    let mut state = seed;
    let mut next = || flypipe_rng::splitmix64(&mut state);
    let mut sq = vec![0f64; act_dim];
    let mut dist = 0f64;
    let mut counted = 0usize;
    for _ in 0..queries {
        if from.is_empty() {
            break;
        }
        let q = from[(next() % from.len() as u64) as usize];
        let zq = &z[q * w..(q + 1) * w];
        let mut best: Vec<(f32, usize)> = Vec::with_capacity(k + 1);
        for r in 0..n {
            if s.episode[r] == s.episode[q] {
                continue;
            }
            let zr = &z[r * w..(r + 1) * w];
            let d: f32 = zq.iter().zip(zr).map(|(a, b)| (a - b) * (a - b)).sum();
            if best.len() < k || d < best[best.len() - 1].0 {
                let pos = best.partition_point(|x| x.0 <= d);
                best.insert(pos, (d, r));
                best.truncate(k);
            }
        }
        for &(d, r) in &best {
            dist += d as f64 / w as f64;
            for dd in 0..act_dim {
                sq[dd] += (s.expert_mean[q * act_dim + dd] as f64 - s.expert_mean[r * act_dim + dd] as f64).powi(2);
            }
            counted += 1;
        }
    }
    let c = counted.max(1) as f64;
    let ratio = |r: Range<usize>| {
        let num: f64 = r.clone().map(|d| sq[d] / c).sum();
        let den: f64 = r.map(|d| 2.0 * av[d]).sum();
        if den > 0.0 { num / den } else { f64::NAN }
    };
    let mut out = Vec::new();
    let mut d0 = 0;
    for (name, size) in blocks {
        out.push((name.clone(), ratio(d0..d0 + size)));
        d0 += size;
    }
    Ambiguity { all: ratio(0..act_dim), blocks: out, neighbour_obs_distance: dist / c }
}
