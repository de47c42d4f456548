//! The undirected weighted graph a layout runs on, in CSR form with both directions stored.

use anyhow::{bail, Result};

/// An undirected graph with positive edge weights: for node `i`, its neighbours (ascending) and
/// the weights of the edges to them. Every edge is stored twice, once from each end.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    offsets: Vec<usize>,
    neighbors: Vec<u32>,
    weights: Vec<f64>,
}

impl Graph {
    /// Builds the graph on nodes `0..n` from weighted pairs, direction ignored: `(i, j, w)` and
    /// `(j, i, v)` (and repeats of either) merge into one edge of weight `w + v`, in input order.
    /// Self-loops are dropped (they exert no force and do not count towards a degree). Errors on
    /// an endpoint outside `0..n` or a weight that is not finite and positive.
    pub fn from_edges(n: usize, edges: impl IntoIterator<Item = (u32, u32, f64)>) -> Result<Graph> {
        if n > u32::MAX as usize {
            bail!("{n} nodes: at most {} are supported", u32::MAX);
        }
        let mut pairs: Vec<(u32, u32, f64)> = Vec::new();
        for (row, (i, j, w)) in edges.into_iter().enumerate() {
            if i as usize >= n || j as usize >= n {
                bail!("edge {row} ({i}, {j}): endpoint outside 0..{n}");
            }
            if !(w.is_finite() && w > 0.0) {
                bail!("edge {row} ({i}, {j}): weight {w} is not finite and positive");
            }
            if i != j {
                pairs.push((i.min(j), i.max(j), w));
            }
        }
        // A stable sort keeps repeats in input order, so their sum is fixed by the input.
        pairs.sort_by_key(|&(a, b, _)| (a, b));
        let mut merged: Vec<(u32, u32, f64)> = Vec::with_capacity(pairs.len());
        for (a, b, w) in pairs {
            match merged.last_mut() {
                Some(last) if (last.0, last.1) == (a, b) => last.2 += w,
                _ => merged.push((a, b, w)),
            }
        }
        let mut offsets = vec![0usize; n + 1];
        for &(a, b, _) in &merged {
            offsets[a as usize + 1] += 1;
            offsets[b as usize + 1] += 1;
        }
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets[..n].to_vec();
        let mut neighbors = vec![0u32; 2 * merged.len()];
        let mut weights = vec![0f64; 2 * merged.len()];
        // Pairs are sorted by (low, high): each node receives its lower neighbours (as the high
        // end, in order of the low end) before its higher ones (as the low end, in order), so
        // every row comes out ascending.
        for &(a, b, w) in &merged {
            for (from, to) in [(a, b), (b, a)] {
                let k = fill[from as usize];
                neighbors[k] = to;
                weights[k] = w;
                fill[from as usize] += 1;
            }
        }
        Ok(Graph { offsets, neighbors, weights })
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Number of undirected edges (each counted once).
    pub fn edge_count(&self) -> usize {
        self.neighbors.len() / 2
    }

    /// Number of distinct neighbours of node `i`.
    pub fn degree(&self, i: usize) -> usize {
        self.offsets[i + 1] - self.offsets[i]
    }

    /// Node `i`'s neighbours in ascending order.
    pub fn neighbors(&self, i: usize) -> &[u32] {
        &self.neighbors[self.offsets[i]..self.offsets[i + 1]]
    }

    /// The weights of node `i`'s edges, aligned with [`Graph::neighbors`].
    pub fn weights(&self, i: usize) -> &[f64] {
        &self.weights[self.offsets[i]..self.offsets[i + 1]]
    }

    /// Row offsets of the CSR: node `i`'s entries are `offsets()[i]..offsets()[i + 1]`.
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }

    /// Every stored neighbour entry (both directions), row after row.
    pub fn all_weights(&self) -> &[f64] {
        &self.weights
    }
}
