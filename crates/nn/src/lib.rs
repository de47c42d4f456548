//! The connectome-constrained network on libtorch (through `tch`).
//!
//! For now: [`sparse`], the fixed sparse matrix product the model's message passing needs.

pub mod sparse;

pub use sparse::SparseMatrix;
