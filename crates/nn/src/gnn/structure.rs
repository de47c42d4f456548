//! The graph as the standard GNN layers see it. Messages go from source `j` to target `i` along
//! each stored entry `W[i][j]` of the connectome's CSR operator (rows are targets, as in
//! FlyGM's `M = W H`). Edge weights are not used: PyG's GraphSAGE, EdgeConv and PNA take none,
//! and GCN's symmetric normalisation needs non-negative weights, which the signed connectome
//! does not have (every layer sees unit weights, as the paper's non-connectome graph models do).
//!
//! Self-loops follow each PyG layer: GCN adds one to every node that lacks one
//! (`add_remaining_self_loops`), GAT removes the stored ones and adds one per node, SAGE,
//! EdgeConv and PNA use the edges as stored.

use crate::sparse::SparseMatrix;
use anyhow::{ensure, Result};
use tch::{Kind, Tensor};

/// A fixed directed graph prepared for the standard GNN layers.
#[derive(Debug)]
pub struct GnnGraph {
    /// Number of nodes.
    pub n: usize,
    /// Message sources `[E]` (i64), the edges as stored.
    pub src: Tensor,
    /// Message targets `[E]` (i64).
    pub dst: Tensor,
    /// GAT's edges: stored self-loops removed, one self-loop per node appended.
    pub src_gat: Tensor,
    /// Targets of GAT's edges.
    pub dst_gat: Tensor,
    /// In-degree of every node (stored edges, self-loops included).
    pub in_degree: Vec<usize>,
    /// In-degrees clamped to at least 1, `[N]` (float; PNA's mean and scalers).
    pub degree_clamped: Tensor,
    /// GCN's propagation `D^-1/2 (A + I) D^-1/2`, `D` the in-degrees of `A + I`.
    pub gcn: SparseMatrix,
    /// SAGE's neighbour mean: row `i` holds `1 / in_degree(i)` at each in-neighbour (empty rows
    /// for nodes without one).
    pub mean: SparseMatrix,
    /// PNA's `delta`: the mean over nodes of `ln(d + 1)`, `d` the in-degree (PyG's
    /// `avg_deg['log']` from the in-degree histogram).
    pub pna_delta: f64,
}

impl GnnGraph {
    /// Moves every tensor and operator to `device`.
    pub fn to_device(&mut self, device: tch::Device) {
        for t in [&mut self.src, &mut self.dst, &mut self.src_gat, &mut self.dst_gat, &mut self.degree_clamped] {
            *t = t.to_device(device);
        }
        self.gcn = self.gcn.to_device(device);
        self.mean = self.mean.to_device(device);
    }

    /// From a square CSR pattern: `row_ptr` (`n + 1`) and the column (source) of each entry.
    pub fn from_csr(n: usize, row_ptr: &[i32], col: &[i32]) -> Result<GnnGraph> {
        ensure!(row_ptr.len() == n + 1, "row_ptr has {} entries for {n} nodes", row_ptr.len());
        ensure!(row_ptr[0] == 0 && row_ptr[n] as usize == col.len(), "row_ptr must run from 0 to the number of edges");
        ensure!(col.iter().all(|&c| c >= 0 && (c as usize) < n), "a column index is outside 0..{n}");
        let mut src = Vec::with_capacity(col.len());
        let mut dst = Vec::with_capacity(col.len());
        let mut in_degree = vec![0usize; n];
        for i in 0..n {
            let (a, b) = (row_ptr[i] as usize, row_ptr[i + 1] as usize);
            ensure!(a <= b, "row_ptr decreases at row {i}");
            in_degree[i] = b - a;
            for &j in &col[a..b] {
                src.push(j as i64);
                dst.push(i as i64);
            }
        }
        // GCN: A without its self-loops, plus I; D = its in-degrees.
        let mut d_hat = vec![1.0f64; n];
        for (&j, &i) in src.iter().zip(&dst) {
            if i != j {
                d_hat[i as usize] += 1.0;
            }
        }
        let (mut gr, mut gc, mut gv) = (Vec::new(), Vec::new(), Vec::new());
        for (&j, &i) in src.iter().zip(&dst) {
            if i != j {
                gr.push(i as i32);
                gc.push(j as i32);
                gv.push((1.0 / (d_hat[i as usize] * d_hat[j as usize]).sqrt()) as f32);
            }
        }
        for i in 0..n {
            gr.push(i as i32);
            gc.push(i as i32);
            gv.push((1.0 / d_hat[i]) as f32);
        }
        let gcn = SparseMatrix::from_coo(n, n, &gr, &gc, &gv)?;
        let mv: Vec<f32> = dst.iter().map(|&i| 1.0 / in_degree[i as usize] as f32).collect();
        let mean = SparseMatrix::from_csr(n, n, row_ptr, col, &mv)?;
        let (mut sg, mut dg): (Vec<i64>, Vec<i64>) = src.iter().zip(&dst).filter(|(j, i)| j != i).map(|(&j, &i)| (j, i)).unzip();
        sg.extend(0..n as i64);
        dg.extend(0..n as i64);
        let pna_delta = in_degree.iter().map(|&d| ((d + 1) as f64).ln()).sum::<f64>() / n.max(1) as f64;
        let clamped: Vec<f32> = in_degree.iter().map(|&d| d.max(1) as f32).collect();
        Ok(GnnGraph {
            n,
            src: Tensor::from_slice(&src),
            dst: Tensor::from_slice(&dst),
            src_gat: Tensor::from_slice(&sg),
            dst_gat: Tensor::from_slice(&dg),
            in_degree,
            degree_clamped: Tensor::from_slice(&clamped),
            gcn,
            mean,
            pna_delta,
        })
    }

    /// Number of stored edges.
    pub fn n_edges(&self) -> usize {
        self.src.size()[0] as usize
    }

    /// The operators and degrees in `kind` (e.g. `Double`, for checks against PyG in float64).
    pub fn to_kind(&self, kind: Kind) -> GnnGraph {
        GnnGraph {
            n: self.n,
            src: self.src.shallow_clone(),
            dst: self.dst.shallow_clone(),
            src_gat: self.src_gat.shallow_clone(),
            dst_gat: self.dst_gat.shallow_clone(),
            in_degree: self.in_degree.clone(),
            degree_clamped: self.degree_clamped.to_kind(kind),
            gcn: self.gcn.to_kind(kind),
            mean: self.mean.to_kind(kind),
            pna_delta: self.pna_delta,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Edges 0->1, 0->2, 1->2, 2->0, 3->2 and the self-loop 2->2 (rows are targets).
    fn four() -> GnnGraph {
        // row 0: from 2; row 1: from 0; row 2: from 0, 1, 3, 2; row 3: none.
        GnnGraph::from_csr(4, &[0, 1, 2, 6, 6], &[2, 0, 0, 1, 3, 2]).unwrap()
    }

    fn dense(m: &SparseMatrix) -> Vec<Vec<f64>> {
        let eye = Tensor::eye(4, (Kind::Float, tch::Device::Cpu));
        let d = m.matmul(&eye).unwrap();
        (0..4).map(|i| (0..4).map(|j| d.double_value(&[i, j])).collect()).collect()
    }

    #[test]
    fn propagation_matrices_by_hand() {
        let g = four();
        assert_eq!(g.in_degree, [1, 1, 4, 0]);
        assert_eq!(g.n_edges(), 6);
        // GCN: D = in-degrees of A + I without the stored self-loop: 2, 2, 4, 1.
        let s = |a: f64, b: f64| 1.0 / (a * b).sqrt();
        let want = [
            [0.5, 0.0, s(2.0, 4.0), 0.0],
            [0.5, 0.5, 0.0, 0.0],
            [s(4.0, 2.0), s(4.0, 2.0), 0.25, s(4.0, 1.0)],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let got = dense(&g.gcn);
        for i in 0..4 {
            for j in 0..4 {
                assert!((got[i][j] - want[i][j]).abs() < 1e-6, "gcn[{i}][{j}] = {} not {}", got[i][j], want[i][j]);
            }
        }
        // SAGE's mean: node 2 averages its four in-neighbours (itself included), node 3 none.
        let m = dense(&g.mean);
        assert_eq!(m[2], [0.25, 0.25, 0.25, 0.25]);
        assert_eq!(m[3], [0.0; 4]);
        assert_eq!(m[0], [0.0, 0.0, 1.0, 0.0]);
        // GAT: the stored self-loop replaced by one self-loop per node: 5 + 4 edges.
        assert_eq!(g.src_gat.size(), [9]);
        let delta = (2f64.ln() * 2.0 + 5f64.ln() + 1f64.ln()) / 4.0;
        assert!((g.pna_delta - delta).abs() < 1e-12);
        assert!(GnnGraph::from_csr(4, &[0, 1, 2, 6], &[2, 0, 0, 1, 3, 2]).is_err(), "short row_ptr");
        assert!(GnnGraph::from_csr(4, &[0, 1, 2, 6, 6], &[2, 0, 0, 1, 4, 2]).is_err(), "column out of range");
    }
}
