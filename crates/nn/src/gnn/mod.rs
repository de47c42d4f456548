//! The standard GNN layers of paper App. H (GCN, EdgeConv, GAT, GraphSAGE, PNA), as PyTorch
//! Geometric 2.8 defines them, over the connectome's directed edges, for node features batched
//! over environments (`[N, B, F]`, neuron-major like FlyGM's state).
//!
//! - [`structure`]: the graph as these layers see it: edge lists, degrees, and the two fixed
//!   propagation matrices (GCN's normalised adjacency, SAGE's neighbour mean) as CSR operators;
//! - [`conv`]: the five layers. GCN and SAGE run through the CSR product (no edge-sized
//!   tensor); GAT, EdgeConv and PNA gather per edge and reduce per target node;
//! - [`budget`]: what a configuration keeps in memory for the backward pass, so that one over a
//!   stated budget is refused before anything is allocated;
//! - [`policy`]: FlyGM's body (encoder, afferent gate, efferent decoder, Gaussian head) with a
//!   stack of these layers as its message passing, behind the one policy interface.
//!
//! `crates/nn/tests/gnn_pyg.rs` checks every layer against PyG's own outputs and input
//! gradients on a 4-node graph (fixture and the script that wrote it in `tests/fixtures/`).

pub mod budget;
pub mod conv;
pub mod policy;
pub mod structure;

pub use budget::{Budget, LayerKind};
pub use conv::{EdgeConv, GatConv, GcnConv, PnaConv, SageConv};
pub use policy::{GnnConfig, GnnLayer, GnnPolicy};
pub use structure::GnnGraph;
