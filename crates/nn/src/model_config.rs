//! What to build: every model's architecture parameters and the policy around it, as plain
//! data ([`PolicyConfig`] holds a [`ModelConfig`]), written as JSON next to the weights so a
//! checkpoint reloads ([`crate::checkpoint`]). The models (`flygm`, `mlp`, `snn`, `gnn`) and the
//! factory ([`crate::models::build`]) read these; this module depends on none of them.

use crate::graph::{OperatorScale, Topology, Weights};
use serde::{Deserialize, Serialize};

/// How `f_psi` updates a neuron's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Update {
    /// `H[v] <- f_psi([M[v] || eta_v])` (Alg. 1).
    Replace,
    /// A convex gate between the previous state and `f_psi`'s output (App. A: "gated updates
    /// combining previous states and incoming messages").
    Gated,
}

/// When observations enter the afferent neurons.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Inject {
    /// Once per control step, before the K rounds (Alg. 1, line 5).
    Once,
    /// Before every round.
    EveryRound,
}

/// Output non-linearity of `f_psi`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PsiOutput {
    /// `tanh`: states bounded in (-1, 1), like the afferent gate's.
    Tanh,
    /// No non-linearity after the last linear layer.
    Identity,
}

/// Whether the K rounds of a control step share one `f_psi`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PsiWeights {
    /// One `f_psi` applied K times (weight-tied rounds, our reading of Alg. 1's loop).
    #[default]
    Tied,
    /// A separate `f_psi` per round (App. A's "four message-passing layers" read as distinct
    /// layers); the update gate stays shared.
    Untied,
}

/// Initialisation of FlyGM's encoder, gate, `f_psi` and decoder layers (the Gaussian head
/// always uses PyTorch's default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LayerInit {
    /// He-uniform weights (std `sqrt(2 / fan_in)`), zero biases: the signal keeps its scale
    /// through the K rounds.
    He,
    /// PyTorch's `nn.Linear` default (weights and biases uniform in `±1/sqrt(fan_in)`): the
    /// variance shrinks about 3x per layer, so at initialisation the action barely depends on
    /// the observation after K rounds (measured: learning is several times slower).
    Torch,
}

/// FlyGM's architecture parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlyGmConfig {
    /// Node channels `C` (paper App. A: 32).
    pub channels: usize,
    /// Message-passing rounds `K` per control step (paper App. A: 4).
    pub rounds: usize,
    /// Encoder width `d_enc` (paper Sec. 3.1: 32).
    pub enc_dim: usize,
    /// Descriptor variant (paper App. G).
    pub descriptors: Descriptors,
    /// Descriptor size `D` (ignored for `descriptors: none`).
    pub descriptor_dim: usize,
    /// Hidden widths of `f_psi` (ReLU between layers); its output has `C` channels.
    pub psi_hidden: Vec<usize>,
    /// Output non-linearity of `f_psi`.
    pub psi_output: PsiOutput,
    /// One `f_psi` for all rounds or one per round (absent in older checkpoints = tied).
    #[serde(default)]
    pub psi_weights: PsiWeights,
    /// Replace or gated update.
    pub update: Update,
    /// When the afferent gate runs.
    pub inject: Inject,
    /// Hidden widths of the decoder MLP (ReLU).
    pub dec_hidden: Vec<usize>,
    /// Layer initialisation.
    pub init: LayerInit,
    /// Edge weights (applied when the graph is loaded; recorded here).
    pub weights: Weights,
    /// Which graph (recorded here; the stage picks the folder).
    pub topology: Topology,
    /// How `W` is scaled when the graph is loaded (recorded here so a checkpoint reloads onto
    /// the same operator; absent in older checkpoints = as stored).
    #[serde(default)]
    pub operator: OperatorScale,
}

/// MLP widths.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MlpConfig {
    /// Hidden widths (paper: [512, 512, 512, 512]).
    pub hidden: Vec<usize>,
}

/// SNN widths and neuron constants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SnnConfig {
    /// Widths of the spiking layers (paper App. F: [32, 512, 512, 512, 512]).
    pub widths: Vec<usize>,
    /// Membrane time constant (paper App. F: 2.0).
    pub tau: f64,
    /// Firing threshold (SpikingJelly default 1.0).
    pub v_threshold: f64,
    /// Reset potential (SpikingJelly default 0.0).
    pub v_reset: f64,
    /// ATan surrogate sharpness (SpikingJelly default 2.0).
    pub surrogate_alpha: f64,
}

/// Which standard GNN layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GnnLayer {
    /// GCN (Kipf & Welling).
    Gcn,
    /// EdgeConv, the layer of PyG's EdgeCNN (Wang et al.).
    Edgeconv,
    /// GAT, one head (Velickovic et al.).
    Gat,
    /// GraphSAGE with mean aggregation (Hamilton et al.).
    Sage,
    /// PNA (Corso et al.).
    Pna,
}

/// A standard-GNN policy's architecture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnnConfig {
    /// The layer.
    pub layer: GnnLayer,
    /// Node embedding dimension (paper App. H: GCN 16, EdgeCNN 4, GAT 8, SAGE 16, PNA 4).
    pub dim: usize,
    /// Layers per control step (paper App. H: GCN 4, EdgeCNN 2, GAT 2, SAGE 4, PNA 2).
    pub depth: usize,
    /// Encoder width (FlyGM's `enc_dim`).
    pub enc_dim: usize,
    /// Hidden widths of the decoder MLP (FlyGM's `dec_hidden`).
    pub dec_hidden: Vec<usize>,
    /// Which graph's edges (recorded; the stage picks the folder). Always read unweighted.
    pub topology: Topology,
}

/// Which model, with its architecture parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum ModelConfig {
    /// The connectome graph model (paper Sec. 3.1, Alg. 1).
    Flygm(FlyGmConfig),
    /// The MLP baseline (paper Sec. 4.1, App. A expert architecture).
    Mlp(MlpConfig),
    /// The spiking baseline (paper App. F).
    Snn(SnnConfig),
    /// A standard GNN on the connectome's edges (paper App. H).
    Gnn(GnnConfig),
}

/// Everything needed to build (or rebuild) a policy, except a FlyGM model's graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyConfig {
    /// Observation length.
    pub obs_dim: usize,
    /// Action length.
    pub act_dim: usize,
    /// RunningNorm: clip normalised observations to `±norm_clip` (our choice: 10).
    pub norm_clip: f64,
    /// RunningNorm: variance floor (our choice: 1e-8).
    pub norm_eps: f64,
    /// Standard-deviation floor added after the softplus head (our choice).
    pub min_std: f64,
    /// Ranges `[start, end)` of observation values the model never sees: set to 0 after
    /// normalisation, so no weight gets a signal from them (an ablation: the `flygm_no_vision`
    /// variant is blind to the eye images). Empty: it sees everything.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub blind: Vec<[usize; 2]>,
    /// The model.
    pub model: ModelConfig,
}

/// Descriptor variant (paper App. G).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Descriptors {
    /// One trainable `eta_v` per neuron (the full model).
    PerNeuron,
    /// One per super_class, shared by its neurons ("Shared Desc").
    PerSuperClass,
    /// No descriptor ("No Desc"): `f_psi` sees only `M[v]`.
    None,
}
