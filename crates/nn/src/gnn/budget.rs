//! What a stack of standard GNN layers keeps for the backward pass, estimated before anything
//! is allocated, so that a configuration over a stated budget is refused with a message rather
//! than failing (or swapping) halfway through a training run.
//!
//! The estimate counts the tensors each layer of [`super::conv`] creates and autograd keeps,
//! per layer, control step and environment, in elements of the compute type:
//!
//! ```text
//! GCN       3 N F                  x Theta, its propagation, the output
//! SAGE      4 N F                  neighbour mean, both maps, the output
//! GAT       E' (2F + 4) + N (3F + 2)   scores (pre/post LeakyReLU, exp, alpha), gathered and
//!                                  weighted messages; E' = E without self-loops + N
//! EdgeConv  4 E F + 3 N F          per-edge pre-activation, ReLU, second linear, max indices
//! PNA       4 E F + 31 N F         per-edge message, its square, min/max sources; the 13 F
//!                                  concatenation and the aggregates
//! ```
//!
//! (`F` the node dimension, `N` nodes, `E` stored edges.) Training through time keeps every
//! control step of a sequence, so the total is that times depth x steps x batch. The figures
//! are a model of this implementation, not of PyG's; parameters, optimizer state and libtorch's
//! workspace come on top. Against the measured peak RSS (`cargo bench -p flypipe-nn --bench
//! flygm_step`, 2,000 neurons, 36,790 edges, batch 8 x 8 steps, 2026-12-17; peak minus ~150 MiB
//! of libtorch and graph): GCN 94 MiB estimated / 87 measured, SAGE 125 / 129, GAT 404 / 543,
//! EdgeCNN 299 / 340, PNA 408 / 334, i.e. within 0.8-1.35x.

use anyhow::{bail, Result};

/// Which layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayerKind {
    /// [`super::GcnConv`].
    Gcn,
    /// [`super::SageConv`].
    Sage,
    /// [`super::GatConv`].
    Gat,
    /// [`super::EdgeConv`].
    EdgeConv,
    /// [`super::PnaConv`].
    Pna,
}

impl LayerKind {
    /// The layer's name as the paper's Table (App. H) writes it.
    pub fn name(self) -> &'static str {
        match self {
            LayerKind::Gcn => "GCN",
            LayerKind::Sage => "GraphSAGE",
            LayerKind::Gat => "GAT",
            LayerKind::EdgeConv => "EdgeCNN",
            LayerKind::Pna => "PNA",
        }
    }

    /// Elements one layer keeps per control step and environment.
    pub fn elements_per_layer(self, n: u64, e: u64, f: u64) -> u64 {
        match self {
            LayerKind::Gcn => 3 * n * f,
            LayerKind::Sage => 4 * n * f,
            LayerKind::Gat => (e + n) * (2 * f + 4) + n * (3 * f + 2),
            LayerKind::EdgeConv => 4 * e * f + 3 * n * f,
            LayerKind::Pna => 4 * e * f + 31 * n * f,
        }
    }
}

/// A configuration to size: graph, layer, node dimension and depth, and how much of it
/// training keeps at once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// The layer.
    pub kind: LayerKind,
    /// Nodes.
    pub nodes: u64,
    /// Stored edges.
    pub edges: u64,
    /// Node dimension.
    pub dim: u64,
    /// Layers (message-passing rounds) per control step.
    pub depth: u64,
    /// Environments (or sequences) in a batch.
    pub batch: u64,
    /// Control steps kept for backpropagation through time.
    pub steps: u64,
    /// Bytes per element (4 for f32).
    pub bytes_per_element: u64,
}

impl Budget {
    /// The estimated bytes kept for the backward pass.
    pub fn bytes(&self) -> u64 {
        self.kind.elements_per_layer(self.nodes, self.edges, self.dim) * self.depth * self.batch * self.steps * self.bytes_per_element
    }

    /// Refuses the configuration when its estimate exceeds `limit` bytes, naming what to lower.
    pub fn check(&self, limit: u64) -> Result<u64> {
        let b = self.bytes();
        if b > limit {
            bail!(
                "{} with node dimension {} and depth {} on {} nodes and {} edges would keep ~{:.1} GiB for the backward pass \
                 (batch {} x {} steps), over the budget of {:.1} GiB: lower the dimension, the depth, the batch or the sequence length",
                self.kind.name(),
                self.dim,
                self.depth,
                self.nodes,
                self.edges,
                b as f64 / (1u64 << 30) as f64,
                self.batch,
                self.steps,
                limit as f64 / (1u64 << 30) as f64
            );
        }
        Ok(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_adds_up_and_refuses_over_budget() {
        let b = Budget { kind: LayerKind::Gcn, nodes: 10, edges: 40, dim: 8, depth: 4, batch: 2, steps: 8, bytes_per_element: 4 };
        assert_eq!(b.bytes(), 3 * 10 * 8 * 4 * 2 * 8 * 4);
        assert_eq!(b.check(b.bytes()).unwrap(), b.bytes());
        let e = b.check(b.bytes() - 1).unwrap_err().to_string();
        assert!(e.starts_with("GCN with node dimension 8 and depth 4 on 10 nodes and 40 edges would keep"), "{e}");
        // Edge-sized layers grow with the edges, GCN and SAGE do not.
        let more = |k: LayerKind| Budget { kind: k, edges: 400, ..b }.bytes() - Budget { kind: k, ..b }.bytes();
        assert_eq!(more(LayerKind::Gcn), 0);
        assert_eq!(more(LayerKind::Sage), 0);
        assert!(more(LayerKind::Gat) > 0 && more(LayerKind::EdgeConv) > 0 && more(LayerKind::Pna) > 0);
        // At v783 size (139,255 nodes, ~2.7M edges over the 5-synapse threshold), batch 1, one
        // step: the paper's EdgeCNN (dim 4, depth 2) is ~0.4 GiB, at FlyGM's dim 32 and depth 4
        // it is 8x x 2x that.
        let v783 = Budget { kind: LayerKind::EdgeConv, nodes: 139_255, edges: 2_700_000, dim: 4, depth: 2, batch: 1, steps: 1, bytes_per_element: 4 };
        let small = v783.bytes();
        let big = Budget { dim: 32, depth: 4, ..v783 }.bytes();
        assert!((0.3e9..0.5e9).contains(&(small as f64)), "{small}");
        assert_eq!(big, small * 16);
    }
}
