//! flypipe's runner as a library: the pipeline file, the instance graph, cache keys, the
//! content-addressed store, stage execution and the commands built on them.
//!
//! The binary `flypipe` (src/main.rs) is a thin command-line layer over [`commands`].

pub mod graph;
pub mod pipeline;
pub mod value;
