//! A standard-GNN policy (paper App. H): FlyGM's body with a standard GNN in place of FlyGM's
//! message passing, so that the comparison isolates the layer. The same node partition and
//! edges (the connectome's, unweighted), the same encoder, afferent gate, efferent decoder and
//! Gaussian head; no neuron descriptors (they are FlyGM's own):
//!
//! ```text
//! x~   = ReLU(Enc(RunningNorm(x_t)))
//! H[Va] <- tanh(W_g [H[Va] || x~] + b_g)            once per control step
//! for each of the `depth` layers: H <- tanh(Layer(H))   (GCN | SAGE | GAT | EdgeConv | PNA)
//! a_t ~ N(mu, sigma), (mu, sigma) = heads(ReLU-MLP(flatten(H[Ve])))
//! ```
//!
//! `H` (`[N, B, dim]`) is the recurrent state, carried between control steps and cleared at an
//! episode's start, as FlyGM's. The `tanh` after every layer is our choice: it bounds the
//! recurrent state as FlyGM's `f_psi` does (PyG's models put a ReLU between layers and nothing
//! after the last, for a feed-forward use).

use super::conv::{EdgeConv, GatConv, GcnConv, PnaConv, SageConv};
use super::structure::GnnGraph;
pub use crate::model_config::{GnnConfig, GnnLayer};
use crate::graph::ModelGraph;
use crate::layers::{GaussianHead, Linear};
use crate::policy::{Gaussian, ModelConfig, Policy, PolicyConfig, PolicyCore};
use crate::running_norm::RunningNorm;
use crate::state::NodeState;
use anyhow::{bail, ensure, Result};
use tch::{Kind, Tensor};

enum Layer {
    Gcn(GcnConv),
    Sage(SageConv),
    Gat(GatConv),
    Edge(EdgeConv),
    Pna(PnaConv),
}

impl Layer {
    fn forward(&self, g: &GnnGraph, x: &Tensor) -> Tensor {
        match self {
            Layer::Gcn(l) => l.forward(g, x),
            Layer::Sage(l) => l.forward(g, x),
            Layer::Gat(l) => l.forward(g, x),
            Layer::Edge(l) => l.forward(g, x),
            Layer::Pna(l) => l.forward(g, x),
        }
    }
}

impl GnnLayer {
    /// The memory-budget kind of this layer.
    pub fn kind(self) -> super::LayerKind {
        match self {
            GnnLayer::Gcn => super::LayerKind::Gcn,
            GnnLayer::Edgeconv => super::LayerKind::EdgeConv,
            GnnLayer::Gat => super::LayerKind::Gat,
            GnnLayer::Sage => super::LayerKind::Sage,
            GnnLayer::Pna => super::LayerKind::Pna,
        }
    }
}

/// A standard-GNN policy on one graph.
pub struct GnnPolicy {
    core: PolicyCore,
    g: GnnConfig,
    graph: ModelGraph,
    gnn: GnnGraph,
    aff: Tensor,
    eff: Tensor,
    enc: Linear,
    gate: Linear,
    layers: Vec<Layer>,
    dec: Vec<Linear>,
    head: GaussianHead,
    h: NodeState,
}

impl GnnPolicy {
    /// Builds the model on `graph`'s edges and partition (parameters from libtorch's current
    /// generator state).
    pub fn new(cfg: PolicyConfig, graph: ModelGraph, norm: RunningNorm) -> Result<Self> {
        let ModelConfig::Gnn(g) = &cfg.model else { bail!("GnnPolicy::new: not a GNN config") };
        let g = g.clone();
        ensure!(g.dim > 0 && g.depth > 0 && g.enc_dim > 0, "GNN: dim, depth and enc_dim must be positive");
        let (row_ptr, col) = csr_pattern(&graph)?;
        let gnn = GnnGraph::from_csr(graph.n(), &row_ptr, &col)?;
        let core = PolicyCore::new(cfg.clone(), norm);
        let root = core.vs.root();
        let he = |p: tch::nn::Path, i: usize, o: usize| Linear::with_gain(p, i, o, std::f64::consts::SQRT_2);
        let enc = he(&root / "encoder", cfg.obs_dim, g.enc_dim);
        let gate = he(&root / "afferent_gate", g.dim + g.enc_dim, g.dim);
        let layers = (0..g.depth)
            .map(|k| {
                let p = &root / "gnn" / k;
                match g.layer {
                    GnnLayer::Gcn => Layer::Gcn(GcnConv::new(&p, g.dim, g.dim)),
                    GnnLayer::Sage => Layer::Sage(SageConv::new(&p, g.dim, g.dim)),
                    GnnLayer::Gat => Layer::Gat(GatConv::new(&p, g.dim, g.dim)),
                    GnnLayer::Edgeconv => Layer::Edge(EdgeConv::new(&p, g.dim, g.dim)),
                    GnnLayer::Pna => Layer::Pna(PnaConv::new(&p, g.dim, g.dim)),
                }
            })
            .collect();
        let mut dec = Vec::new();
        let mut fan_in = graph.efferent.len() * g.dim;
        for (i, &w) in g.dec_hidden.iter().enumerate() {
            dec.push(he(&root / "decoder" / i, fan_in, w));
            fan_in = w;
        }
        let head = GaussianHead::new(&root / "head", fan_in, cfg.act_dim, cfg.min_std);
        Ok(GnnPolicy { aff: Tensor::from_slice(&graph.afferent), eff: Tensor::from_slice(&graph.efferent), core, g, graph, gnn, enc, gate, layers, dec, head, h: NodeState::default() })
    }
}

/// The row pointers and column indices of the graph's operator (the pattern; values unused).
fn csr_pattern(graph: &ModelGraph) -> Result<(Vec<i32>, Vec<i32>)> {
    let w = graph.w.w();
    let ptr: Vec<i32> = Vec::try_from(w.crow_indices().to_kind(Kind::Int))?;
    let col: Vec<i32> = Vec::try_from(w.col_indices().to_kind(Kind::Int))?;
    Ok((ptr, col))
}

impl Policy for GnnPolicy {
    fn step(&mut self, obs: &Tensor) -> Gaussian {
        let kind = self.enc.ws.kind();
        let b = obs.size()[0];
        let (n, c) = (self.graph.n() as i64, self.g.dim as i64);
        let x = self.core.observe(obs, kind);
        let xe = self.enc.forward(&x).relu();
        let gx = self.gate.part(&xe, c as usize, self.g.enc_dim) + &self.gate.bs;
        let mut h = self.h.current(n, b, c, kind, self.core.device());
        h = crate::layers::inject_afferent(&h, &self.aff, &self.gate, &gx, c as usize);
        for l in &self.layers {
            h = l.forward(&self.gnn, &h).tanh();
        }
        let out = crate::layers::decode_efferent(&h, &self.eff, &self.dec, &self.head);
        self.h.keep(h);
        out
    }

    fn to_device(&mut self, device: tch::Device) {
        self.core.to_device(device);
        self.graph.w = self.graph.w.to_device(device);
        self.gnn.to_device(device);
        for t in [&mut self.aff, &mut self.eff] {
            *t = t.to_device(device);
        }
        self.h.clear();
    }

    crate::state::node_state_policy!(channels: g.dim);
}
