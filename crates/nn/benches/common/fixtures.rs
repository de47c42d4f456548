//! What the nn benchmarks share: FlyGM at the paper's sizes, and the synthetic graph they run on
//! (built once through the real `connectome` stage code and cached under
//! `$CARGO_TARGET_TMPDIR/flypipe-nn-graph-<n>/`; labelled synthetic, never FlyWire).

use flypipe_connectome::pipeline::{self, ConnectomeParams};
use flypipe_connectome::synthetic::{FeatherCompression, Format, SyntheticParams};
use flypipe_nn::flygm::{FlyGmConfig, Inject, LayerInit, PsiOutput, PsiWeights, Update};
use flypipe_nn::graph::{OperatorScale, Weights};
use flypipe_nn::policy::{Descriptors, Topology};
use std::path::PathBuf;
use std::time::Instant;

/// Node channels (paper App. A).
pub const C: usize = 32;
/// Message-passing rounds per control step (paper App. A).
pub const K: usize = 4;
/// Encoder width (paper Sec. 3.1).
pub const ENC: usize = 32;
/// Descriptor size (our choice, as `pipeline.yaml`).
pub const D: usize = 16;
/// `f_psi`'s hidden widths (our choice, as `pipeline.yaml`).
pub const PSI: [usize; 1] = [32];
/// The decoder's hidden widths (our choice, as `pipeline.yaml`).
pub const DEC: [usize; 1] = [256];

/// FlyGM with the sizes above, per-neuron descriptors, weighted edges, He initialisation.
pub fn paper_flygm() -> FlyGmConfig {
    FlyGmConfig {
        channels: C,
        rounds: K,
        enc_dim: ENC,
        descriptors: Descriptors::PerNeuron,
        descriptor_dim: D,
        psi_hidden: PSI.to_vec(),
        psi_output: PsiOutput::Tanh,
        psi_weights: PsiWeights::Tied,
        update: Update::Replace,
        inject: Inject::Once,
        dec_hidden: DEC.to_vec(),
        init: LayerInit::He,
        weights: Weights::Weighted,
        topology: Topology::Connectome,
        operator: OperatorScale::AsStored,
    }
}

/// The graph folder of the synthetic stand-in with `n` neurons, built on first use.
pub fn synthetic_graph(n: usize) -> anyhow::Result<PathBuf> {
    let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("flypipe-nn-graph-{n}"));
    let graph = root.join("connectome");
    if !graph.join("w.csr.safetensors").exists() {
        let t = Instant::now();
        let p = SyntheticParams { neurons: n, formats: vec![Format::Feather], feather_compression: FeatherCompression::Lz4, ..Default::default() };
        pipeline::synthetic_stage(&root.join("synthetic"), &p)?;
        pipeline::connectome_stage(&root.join("synthetic"), &graph, &ConnectomeParams::default())?;
        println!("built the synthetic graph ({n} neurons) in {:.1} s: {}", t.elapsed().as_secs_f64(), graph.display());
    }
    Ok(graph)
}
