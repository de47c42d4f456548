//! The model stages' architecture parameters (`il.params.policy`, `flygm`, `mlp`, `snn`, `gnn`)
//! and what they build: a variant's [`PolicyConfig`] and, for the graph models, its graph read
//! from the `connectome` and `controls` folders. Written once for every stage that trains a
//! model from scratch (`il`, `flight_il`).

use anyhow::Result;
use flypipe_nn::flygm::{FlyGmConfig, Inject, LayerInit, PsiOutput, PsiWeights, Update};
use flypipe_nn::gnn::{Budget, GnnConfig, GnnLayer};
use flypipe_nn::graph::{ModelGraph, OperatorScale, Weights};
use flypipe_nn::mlp::MlpConfig;
use flypipe_nn::models::Variant;
use flypipe_nn::policy::{ModelConfig, PolicyConfig, Topology};
use flypipe_nn::snn::SnnConfig;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::path::Path;

/// FlyGM's architecture; the variant adds topology, weights and descriptors.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlyGmParams {
    /// Channels per neuron (paper C).
    pub channels: usize,
    /// Message-passing rounds per control step (paper K).
    pub rounds: usize,
    /// Encoder width (paper d_enc).
    pub enc_dim: usize,
    /// Per-neuron descriptor length (paper D).
    pub descriptor_dim: usize,
    /// Hidden widths of the message function f_psi.
    pub psi_hidden: Vec<usize>,
    /// What f_psi outputs.
    pub psi_output: PsiOutput,
    /// Whether f_psi is shared or per class.
    pub psi_weights: PsiWeights,
    /// How a neuron's state is updated from its messages.
    pub update: Update,
    /// Where the encoded observation enters.
    pub inject: Inject,
    /// Decoder hidden widths.
    pub dec_hidden: Vec<usize>,
    /// Layer initialisation.
    pub init: LayerInit,
    /// How the connectome's weight matrix is scaled.
    pub operator: OperatorScale,
}

/// A standard GNN's size (paper App. H: node dimension and depth).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnnSize {
    /// Node dimension.
    pub dim: usize,
    /// Layers.
    pub depth: usize,
}

/// The standard GNNs (paper App. H); encoder and decoder widths are FlyGM's.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnnParams {
    /// GCN (App. H).
    pub gcn: GnnSize,
    /// EdgeConv (App. H).
    pub edgecnn: GnnSize,
    /// GAT (App. H).
    pub gat: GnnSize,
    /// GraphSAGE (App. H).
    pub sage: GnnSize,
    /// PNA (App. H).
    pub pna: GnnSize,
    /// What one training update may keep for the backward pass (GiB), estimated before the
    /// model is built (`flypipe_nn::gnn::budget`): over it the instance fails with a message.
    pub memory_budget_gib: f64,
}

impl GnnParams {
    /// The size of `layer`.
    pub fn size(&self, layer: GnnLayer) -> &GnnSize {
        match layer {
            GnnLayer::Gcn => &self.gcn,
            GnnLayer::Edgeconv => &self.edgecnn,
            GnnLayer::Gat => &self.gat,
            GnnLayer::Sage => &self.sage,
            GnnLayer::Pna => &self.pna,
        }
    }
}

/// Shared by every model.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyParams {
    /// Observation normaliser clip (in standard deviations).
    pub norm_clip: f64,
    /// Observation normaliser epsilon.
    pub norm_eps: f64,
    /// Smallest policy standard deviation.
    pub min_std: f64,
}


/// Every model's parameters, borrowed from a stage's own.
#[derive(Debug, Clone, Copy)]
pub struct ModelParams<'a> {
    /// Shared by every model.
    pub policy: &'a PolicyParams,
    /// FlyGM's architecture.
    pub flygm: &'a FlyGmParams,
    /// The MLP.
    pub mlp: &'a MlpConfig,
    /// The SNN.
    pub snn: &'a SnnConfig,
    /// The standard GNNs.
    pub gnn: &'a GnnParams,
}

impl ModelParams<'_> {
    /// `variant`'s policy for `obs_dim -> act_dim`, blind to the observation ranges `blind`.
    pub fn config(&self, variant: Variant, obs_dim: usize, act_dim: usize, blind: Vec<[usize; 2]>) -> PolicyConfig {
        let model = match variant {
            Variant::Graph { topology, weights, descriptors, .. } => ModelConfig::Flygm(FlyGmConfig {
                channels: self.flygm.channels,
                rounds: self.flygm.rounds,
                enc_dim: self.flygm.enc_dim,
                descriptors,
                descriptor_dim: self.flygm.descriptor_dim,
                psi_hidden: self.flygm.psi_hidden.clone(),
                psi_output: self.flygm.psi_output,
                psi_weights: self.flygm.psi_weights,
                update: self.flygm.update,
                inject: self.flygm.inject,
                dec_hidden: self.flygm.dec_hidden.clone(),
                init: self.flygm.init,
                weights,
                topology,
                operator: self.flygm.operator.clone(),
            }),
            Variant::Mlp => ModelConfig::Mlp(self.mlp.clone()),
            Variant::Snn => ModelConfig::Snn(self.snn.clone()),
            Variant::Gnn(layer) => {
                let size = self.gnn.size(layer);
                ModelConfig::Gnn(GnnConfig { layer, dim: size.dim, depth: size.depth, enc_dim: self.flygm.enc_dim, dec_hidden: self.flygm.dec_hidden.clone(), topology: Topology::Connectome })
            }
        };
        PolicyConfig {
            obs_dim,
            act_dim,
            norm_clip: self.policy.norm_clip,
            norm_eps: self.policy.norm_eps,
            min_std: self.policy.min_std,
            blind,
            model,
        }
    }

    /// `variant`'s graph (none for the MLP and the SNN) from the `connectome` and `controls`
    /// folders, what the stage's record says of it, and the data source of a model trained on
    /// it and a dataset from `dataset_source`. A standard GNN is refused when one update of
    /// `batch` sequences of `seq_len` steps would keep more than `gnn.memory_budget_gib`.
    #[allow(clippy::too_many_arguments)]
    pub fn graph(&self, variant: Variant, connectome: &Path, controls: &Path, batch: usize, seq_len: usize, dataset_source: &str) -> Result<(Option<ModelGraph>, serde_json::Value, String)> {
        Ok(match variant {
            Variant::Graph { topology, weights, .. } => {
                let dir = flypipe_nn::graph::folder(topology, connectome, controls);
                let g = ModelGraph::read_with(&dir, weights, &self.flygm.operator)?;
                let stats = flypipe_nn::graph::stats(&dir)?;
                let src = stats["data_source"].as_str().unwrap_or("unknown").to_string();
                let info = json!({
                    "topology": topology, "weights": weights, "neurons": g.n(), "edges": g.w.nnz(),
                    "afferent": g.afferent.len(), "efferent": g.efferent.len(), "super_classes": g.super_classes.len(),
                    "fingerprint": g.fingerprint, "operator": self.flygm.operator, "radius_before": g.radius_before, "radius_after": g.radius_after,
                    // Fewest edges from the afferent set to each efferent neuron: the current observation reaches it within one control step only at <= rounds hops.
                    // (The pattern's, from the folder's stats.json: the weight variant and the scaling keep it.)
                    "efferent_hops": stats["efferent_hops_from_afferent"], "rounds": self.flygm.rounds,
                });
                let ds = format!("{src} connectome ({}); {}", serde_json::to_value(topology)?.as_str().unwrap_or(""), dataset_source);
                (Some(g), info, ds)
            }
            Variant::Gnn(layer) => {
                // The connectome's edges, unit weights (checkpoint::Trained reads it the same way).
                let dir = flypipe_nn::graph::folder(Topology::Connectome, connectome, controls);
                let g = ModelGraph::read_with(&dir, Weights::Unweighted, &OperatorScale::AsStored)?;
                let size = self.gnn.size(layer);
                let budget = Budget {
                    kind: layer.kind(),
                    nodes: g.n() as u64,
                    edges: g.w.nnz() as u64,
                    dim: size.dim as u64,
                    depth: size.depth as u64,
                    batch: batch as u64,
                    steps: seq_len as u64,
                    bytes_per_element: 4,
                };
                let bytes = budget.check((self.gnn.memory_budget_gib * (1u64 << 30) as f64) as u64)?;
                let stats = flypipe_nn::graph::stats(&dir)?;
                let src = stats["data_source"].as_str().unwrap_or("unknown").to_string();
                let info = json!({
                    "topology": Topology::Connectome, "weights": Weights::Unweighted, "neurons": g.n(), "edges": g.w.nnz(),
                    "afferent": g.afferent.len(), "efferent": g.efferent.len(), "fingerprint": g.fingerprint,
                    "layer": layer, "dim": size.dim, "depth": size.depth, "estimated_backward_bytes": bytes,
                    "efferent_hops": stats["efferent_hops_from_afferent"],
                });
                (Some(g), info, format!("{src} connectome (edges only); {}", dataset_source))
            }
            _ => (None, serde_json::Value::Null, format!("{} (no connectome)", dataset_source)),
        })
    }
}
