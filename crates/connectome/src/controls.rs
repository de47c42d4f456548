//! Topology controls (paper Section 4.1): degree-preserving rewiring and Erdos–Renyi, both
//! unit-weighted ("all edges were unweighted with unit strength").
//!
//! Edges are `(pre, post)` pairs of node indices; neither control has self-loops or duplicate
//! edges. Both are pure functions of their seed.

use crate::csr::Csr;
use crate::rng::Rng;
use crate::tables::IdMap;
use serde::Serialize;

#[inline]
fn key(pre: u32, post: u32) -> u64 {
    ((post as u64) << 32) | pre as u64
}

/// What a rewiring did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RewireReport {
    /// Swaps asked for.
    pub swaps_target: u64,
    /// Swaps done.
    pub swaps_done: u64,
    /// Swap attempts (rejected: self-loop or duplicate would arise).
    pub attempts: u64,
}

/// Degree-preserving rewiring by directed double-edge swaps: pick edges `a->b`, `c->d`, replace
/// them by `a->d`, `c->b` unless that makes a self-loop or an existing edge. Every node keeps
/// its exact in- and out-degree. Runs until `swaps` swaps are done or `20 * swaps` attempts.
pub fn rewire(edges: &[(u32, u32)], swaps: u64, seed: u64) -> (Vec<(u32, u32)>, RewireReport) {
    let mut e = edges.to_vec();
    let m = e.len() as u64;
    let mut set: IdMap<u64, ()> = IdMap::with_capacity_and_hasher(e.len() * 2, Default::default());
    for &(a, b) in &e {
        set.insert(key(a, b), ());
    }
    let mut rng = Rng::derive(seed, 0x7e3e);
    let (mut done, mut attempts) = (0u64, 0u64);
    if m >= 2 {
        let max_attempts = swaps.saturating_mul(20);
        while done < swaps && attempts < max_attempts {
            attempts += 1;
            let i = rng.below(m) as usize;
            let j = rng.below(m) as usize;
            let ((a, b), (c, d)) = (e[i], e[j]);
            if i == j || a == c || b == d || a == d || c == b {
                continue;
            }
            if set.contains_key(&key(a, d)) || set.contains_key(&key(c, b)) {
                continue;
            }
            set.remove(&key(a, b));
            set.remove(&key(c, d));
            set.insert(key(a, d), ());
            set.insert(key(c, b), ());
            e[i] = (a, d);
            e[j] = (c, b);
            done += 1;
        }
    }
    (e, RewireReport { swaps_target: swaps, swaps_done: done, attempts })
}

/// Erdos–Renyi `G(n, m)`: `m` distinct directed edges drawn uniformly among the `n (n - 1)`
/// ordered pairs without self-loops.
pub fn erdos_renyi(n: usize, m: usize, seed: u64) -> Vec<(u32, u32)> {
    let possible = n as u128 * (n as u128).saturating_sub(1);
    assert!((m as u128) <= possible, "G(n, m): {m} edges do not fit {n} nodes");
    let mut rng = Rng::derive(seed, 0xe7d5);
    let mut set: IdMap<u64, ()> = IdMap::with_capacity_and_hasher(m * 2, Default::default());
    let mut out = Vec::with_capacity(m);
    if (m as u128) * 2 > possible {
        // Dense: enumerate and shuffle.
        let mut all: Vec<(u32, u32)> =
            (0..n as u32).flat_map(|a| (0..n as u32).filter(move |&b| b != a).map(move |b| (a, b))).collect();
        rng.shuffle(&mut all);
        all.truncate(m);
        return all;
    }
    while out.len() < m {
        let a = rng.below(n as u64) as u32;
        let b = rng.below(n as u64) as u32;
        if a != b && set.insert(key(a, b), ()).is_none() {
            out.push((a, b));
        }
    }
    out
}

/// A unit-weighted CSR `W` (rows = post) from `(pre, post)` edges.
pub fn unit_csr(n: usize, edges: &[(u32, u32)]) -> Csr {
    let mut keys: Vec<u64> = edges.iter().map(|&(a, b)| key(a, b)).collect();
    keys.sort_unstable();
    let rows: Vec<u32> = keys.iter().map(|k| (k >> 32) as u32).collect();
    let cols: Vec<u32> = keys.iter().map(|&k| k as u32).collect();
    Csr::from_sorted(n, n, &rows, &cols, &vec![1.0; keys.len()])
}

/// `(pre, post)` edges of a CSR `W` (rows = post).
pub fn edges_of(w: &Csr) -> Vec<(u32, u32)> {
    let mut out = Vec::with_capacity(w.nnz());
    for r in 0..w.nrows {
        for &c in w.row(r).0 {
            out.push((c as u32, r as u32));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn degrees(n: usize, e: &[(u32, u32)]) -> (Vec<u32>, Vec<u32>) {
        let (mut i, mut o) = (vec![0; n], vec![0; n]);
        for &(a, b) in e {
            o[a as usize] += 1;
            i[b as usize] += 1;
        }
        (i, o)
    }

    fn heavy_graph(n: u32, seed: u64) -> Vec<(u32, u32)> {
        let mut rng = Rng::new(seed);
        let mut set = std::collections::BTreeSet::new();
        for _ in 0..(n * 8) {
            // Skewed: low indices are hubs.
            let a = (rng.f64().powi(3) * n as f64) as u32;
            let b = (rng.f64().powi(2) * n as f64) as u32;
            if a != b {
                set.insert((a, b));
            }
        }
        set.into_iter().collect()
    }

    #[test]
    fn rewiring_keeps_every_degree_and_makes_no_loops_or_duplicates() {
        let n = 400;
        let e = heavy_graph(n, 3);
        let (r, rep) = rewire(&e, 10 * e.len() as u64, 11);
        assert_eq!(r.len(), e.len());
        assert_eq!(degrees(n as usize, &r), degrees(n as usize, &e));
        assert!(r.iter().all(|(a, b)| a != b));
        let set: std::collections::BTreeSet<_> = r.iter().collect();
        assert_eq!(set.len(), r.len(), "duplicates");
        assert!(rep.swaps_done > e.len() as u64, "{rep:?}");
        // Actually rewired: most edges moved.
        let orig: std::collections::BTreeSet<_> = e.iter().collect();
        let kept = r.iter().filter(|x| orig.contains(x)).count();
        assert!(kept < e.len() / 2, "kept {kept} of {}", e.len());
        // Deterministic.
        assert_eq!(rewire(&e, 1000, 11).0, rewire(&e, 1000, 11).0);
        assert_ne!(rewire(&e, 1000, 11).0, rewire(&e, 1000, 12).0);
    }

    #[test]
    fn erdos_renyi_same_counts_no_loops_no_duplicates() {
        for (n, m) in [(300usize, 2000usize), (10, 80), (5, 20)] {
            let e = erdos_renyi(n, m, 5);
            assert_eq!(e.len(), m);
            assert!(e.iter().all(|(a, b)| a != b && (*a as usize) < n && (*b as usize) < n));
            let set: std::collections::BTreeSet<_> = e.iter().collect();
            assert_eq!(set.len(), m);
            let w = unit_csr(n, &e);
            assert_eq!((w.nrows, w.nnz()), (n, m));
            assert!(w.values.iter().all(|v| *v == 1.0));
        }
        assert_eq!(erdos_renyi(300, 2000, 5), erdos_renyi(300, 2000, 5));
    }
}
