//! FlyWire FAFB v783 -> the signed synapse graph that FlyGM uses as its recurrent operator
//! (paper Section 3.1), its topology controls (Section 4.1), and a synthetic stand-in written in
//! the FlyWire file formats.
//!
//! - [`tables`]: readers for the Codex CSV.gz tables and the Zenodo Feather file; errors name
//!   file, row and column ([`error::InputError`]).
//! - [`sign`]: transmitter -> sign rule (paper default: ACh, Glu, Asp, His excitatory; GABA, Gly
//!   inhibitory; DA, 5-HT, OA and unknown neither).
//! - [`build`]: aggregation over neuropils, threshold, `W_vu = N_exc - N_inh`, node table.
//! - [`scaling`]: none / input total / spectral radius (power iteration).
//! - [`csr`]: CSR storage of `W` and `W^T` and its safetensors form.
//! - [`stats`]: `stats.json` and the super_class x super_class matrix.
//! - [`reach`]: hops from the afferent to each efferent neuron (what one control step carries).
//! - [`output`]: the files of a graph folder.
//! - [`pipeline`]: the stage bodies (synthetic, connectome, controls).
//! - [`controls`]: degree-preserving rewiring and Erdos–Renyi, unit-weighted.
//! - [`synthetic`]: the stand-in generator.
//! - [`rng`]: the seeded generator everything random uses.

#![deny(missing_docs)]

pub mod build;
pub mod controls;
pub mod csr;
pub mod error;
pub mod output;
pub mod pipeline;
pub mod reach;
pub mod rng;
pub mod scaling;
pub mod sign;
pub mod stats;
pub mod synthetic;
pub mod tables;

pub use build::{build_from_files, BuildParams, Graph, InputFiles};
pub use error::InputError;
