//! The model factory: the study's model variants by name ([`VARIANTS`], the `il` stage's
//! `model` axis) and building a fresh policy from its config ([`build`]).

use crate::flygm::FlyGm;
use crate::gnn::{GnnLayer, GnnPolicy};
use crate::graph::{ModelGraph, Topology, Weights};
use crate::mlp::Mlp;
use crate::model_config::{Descriptors, ModelConfig, PolicyConfig};
use crate::policy::{global_rng_lock, Policy};
use crate::running_norm::RunningNorm;
use crate::snn::Snn;
use anyhow::{bail, Result};

/// Builds a fresh policy; parameters are drawn from libtorch's generator, seeded with `seed`
/// (under [`global_rng_lock`], so the same seed gives the same parameters in any thread).
/// FlyGM and the GNNs need `graph`.
pub fn build(cfg: &PolicyConfig, graph: Option<ModelGraph>, seed: u64) -> Result<Box<dyn Policy>> {
    if let Some(r) = cfg.blind.iter().find(|r| !(r[0] < r[1] && r[1] <= cfg.obs_dim)) {
        bail!("blind range {:?} is not a non-empty range within the {} observation values", r, cfg.obs_dim);
    }
    let _rng = global_rng_lock();
    tch::manual_seed(seed as i64);
    let norm = RunningNorm::new(cfg.obs_dim, cfg.norm_eps, cfg.norm_clip);
    Ok(match (&cfg.model, graph) {
        (ModelConfig::Flygm(_), Some(g)) => Box::new(FlyGm::new(cfg.clone(), g, norm)?),
        (ModelConfig::Flygm(_), None) => bail!("a FlyGM policy needs its graph"),
        (ModelConfig::Gnn(_), Some(g)) => Box::new(GnnPolicy::new(cfg.clone(), g, norm)?),
        (ModelConfig::Gnn(_), None) => bail!("a GNN policy needs its graph"),
        (ModelConfig::Mlp(_), _) => Box::new(Mlp::new(cfg.clone(), norm)?),
        (ModelConfig::Snn(_), _) => Box::new(Snn::new(cfg.clone(), norm)?),
    })
}

/// The model variants of the study (the `il` stage's `model` matrix axis), by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// A FlyGM variant; `vision: false` is blind to the observation's eye images (an ablation).
    Graph {
        /// Which graph.
        topology: Topology,
        /// Signed weights or unit edges.
        weights: Weights,
        /// The descriptor variant.
        descriptors: Descriptors,
        /// Whether the model sees the eye images.
        vision: bool,
    },
    /// The MLP baseline.
    Mlp,
    /// The SNN baseline.
    Snn,
    /// A standard GNN on the connectome's (unweighted) edges.
    Gnn(GnnLayer),
}

/// `(name, variant)` for every model the study trains: paper Table 1 (FlyGM, DP rewiring,
/// Erdos-Renyi, MLP), App. F (SNN), App. G (the weight x descriptor ablations), App. H (the
/// standard GNNs), and FlyGM blind to the eye images (`flygm_no_vision`, our ablation of the
/// observation's vision block, which needs a dataset made with `walk.vision` on). The graph controls are unit-weighted with per-neuron descriptors (paper
/// Sec. 4.1).
pub const VARIANTS: [(&str, Variant); 16] = [
    ("flygm", graph(Topology::Connectome, Weights::Weighted, Descriptors::PerNeuron)),
    ("flygm_unweighted", graph(Topology::Connectome, Weights::Unweighted, Descriptors::PerNeuron)),
    ("flygm_shared_desc", graph(Topology::Connectome, Weights::Weighted, Descriptors::PerSuperClass)),
    ("flygm_shared_desc_unweighted", graph(Topology::Connectome, Weights::Unweighted, Descriptors::PerSuperClass)),
    ("flygm_no_desc", graph(Topology::Connectome, Weights::Weighted, Descriptors::None)),
    ("flygm_no_desc_unweighted", graph(Topology::Connectome, Weights::Unweighted, Descriptors::None)),
    ("rewired", graph(Topology::Rewired, Weights::Unweighted, Descriptors::PerNeuron)),
    ("erdos_renyi", graph(Topology::ErdosRenyi, Weights::Unweighted, Descriptors::PerNeuron)),
    ("flygm_no_vision", Variant::Graph { topology: Topology::Connectome, weights: Weights::Weighted, descriptors: Descriptors::PerNeuron, vision: false }),
    ("mlp", Variant::Mlp),
    ("snn", Variant::Snn),
    ("gcn", Variant::Gnn(GnnLayer::Gcn)),
    ("edgecnn", Variant::Gnn(GnnLayer::Edgeconv)),
    ("gat", Variant::Gnn(GnnLayer::Gat)),
    ("sage", Variant::Gnn(GnnLayer::Sage)),
    ("pna", Variant::Gnn(GnnLayer::Pna)),
];

const fn graph(topology: Topology, weights: Weights, descriptors: Descriptors) -> Variant {
    Variant::Graph { topology, weights, descriptors, vision: true }
}

impl Variant {
    /// Looks a variant up by its name in [`VARIANTS`].
    pub fn parse(name: &str) -> Result<Variant> {
        match VARIANTS.iter().find(|(n, _)| *n == name) {
            Some((_, v)) => Ok(*v),
            None => bail!(
                "unknown model `{name}`; known: {}",
                VARIANTS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
            ),
        }
    }
}
