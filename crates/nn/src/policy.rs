//! The one interface every model exposes, so that training and evaluation never branch on the
//! model: raw observations in (normalised inside by the model's RunningNorm), a diagonal
//! Gaussian over actions out, any recurrent state (FlyGM's `H`, the SNN's membranes) kept
//! inside and carried from one [`Policy::step`] to the next.
//!
//! Batched environments: `obs` is `[B, obs_dim]`, one row per environment; the state holds one
//! slot per environment. [`Policy::reset`] clears every slot (the start of an episode or of a
//! training sequence), [`Policy::reset_where`] only those whose episode ended. A step with a
//! different `B` than the state's starts from a cleared state.
//!
//! For replaying stored sequences (PPO), the state can be taken out and put back:
//! [`Policy::state`] after a step is the whole state of the current batch,
//! [`Policy::initial_state`] is the cleared state of `b` environments made explicit
//! (`set_state(initial_state(b))` then behaves exactly as `reset()`), and
//! [`Policy::state_batch_dims`] says along which dimension each state tensor holds the
//! environments, which is all [`crate::state::select`] and [`crate::state::cat`] need.
//!
//! [`PolicyConfig`] says what to build; [`build`] builds it. The same config, written as JSON
//! next to the weights, is how a checkpoint is reloaded ([`crate::checkpoint`]).

use crate::flygm::{FlyGm, FlyGmConfig};
use crate::graph::{ModelGraph, Weights};
use crate::mlp::{Mlp, MlpConfig};
use crate::running_norm::RunningNorm;
use crate::snn::{Snn, SnnConfig};
use anyhow::{bail, Result};
use serde::{Deserialize, Serialize};
use tch::{nn::VarStore, Tensor};

/// What every policy step returns: [`crate::gaussian::Gaussian`].
pub use crate::gaussian::Gaussian;

/// Observation in, Gaussian out, recurrent state inside.
pub trait Policy: Send {
    /// One control step for a batch of environments: `obs` `[B, obs_dim]` (raw).
    fn step(&mut self, obs: &Tensor) -> Gaussian;
    /// Clears the state of every environment.
    fn reset(&mut self);
    /// Clears the state of the environments where `done` is true (length `B`).
    fn reset_where(&mut self, done: &[bool]);
    /// Cuts the autograd history of the state (truncated backpropagation through time).
    fn detach_state(&mut self);
    /// The recurrent state (empty for a feed-forward model, and after a reset before the first
    /// step), e.g. to store with a rollout; after a step, the whole state of that step's batch.
    fn state(&self) -> Vec<Tensor>;
    /// Restores a state from [`Policy::state`] (or [`Policy::initial_state`], or one built
    /// with [`crate::state`]).
    fn set_state(&mut self, s: Vec<Tensor>);
    /// The cleared state of `b` environments, explicit: FlyGM zeros `[N, b, C]`, the SNN one
    /// `[b, w]` tensor per layer filled with `v_reset`, the MLP none. `set_state` of it gives
    /// exactly the outputs of [`Policy::reset`].
    fn initial_state(&self, b: usize) -> Vec<Tensor>;
    /// For each tensor of [`Policy::state`], the dimension that indexes environments (FlyGM
    /// `[1]`, the SNN `[0; layers]`, the MLP `[]`).
    fn state_batch_dims(&self) -> Vec<i64>;
    /// The parts every model has: config, normaliser, parameters.
    fn core(&self) -> &PolicyCore;
    /// Mutable access to [`Policy::core`].
    fn core_mut(&mut self) -> &mut PolicyCore;
    /// The observation normaliser (updated by training, frozen otherwise).
    fn obs_norm(&self) -> &RunningNorm {
        &self.core().norm
    }
    /// Mutable access to the normaliser.
    fn obs_norm_mut(&mut self) -> &mut RunningNorm {
        &mut self.core_mut().norm
    }
    /// The trainable (and stored) parameters.
    fn var_store(&self) -> &VarStore {
        &self.core().vs
    }
    /// What was built.
    fn config(&self) -> &PolicyConfig {
        &self.core().cfg
    }
    /// Moves the model to `device`: its parameters (in place, so an optimizer built before or
    /// after sees them), its normaliser and every fixed tensor it holds (the graph, index
    /// lists); the recurrent state is cleared. Inputs may stay on the CPU ([`PolicyCore::observe`]
    /// moves them); outputs are on `device`.
    fn to_device(&mut self, device: tch::Device);
    /// Where the model computes.
    fn device(&self) -> tch::Device {
        self.core().device()
    }
    /// The graph fingerprint the model runs on (`None` for graph-free models).
    fn graph_fingerprint(&self) -> Option<String> {
        None
    }
}

/// What every model holds besides its layers: the config it was built from, its observation
/// normaliser and the store of its parameters (created empty here; the model adds its layers).
pub struct PolicyCore {
    /// What was built.
    pub cfg: PolicyConfig,
    /// The observation normaliser.
    pub norm: RunningNorm,
    /// The parameters, by path.
    pub vs: VarStore,
    /// 0 over the observation values the model does not see ([`PolicyConfig::blind`]), 1
    /// elsewhere; `None` when it sees them all.
    blind_mask: Option<Tensor>,
}

impl PolicyCore {
    /// A core with an empty CPU parameter store ([`PolicyCore::to_device`] moves it).
    pub fn new(cfg: PolicyConfig, norm: RunningNorm) -> Self {
        warm_up_kernels();
        let blind_mask = (!cfg.blind.is_empty()).then(|| {
            let mut m = vec![1f32; cfg.obs_dim];
            for &[a, b] in &cfg.blind {
                m[a.min(cfg.obs_dim)..b.min(cfg.obs_dim)].fill(0.0);
            }
            Tensor::from_slice(&m)
        });
        PolicyCore { cfg, norm, vs: VarStore::new(tch::Device::Cpu), blind_mask }
    }

    /// Moves the parameters, the normaliser and the blind mask to `device` (the part of
    /// [`Policy::to_device`] every model shares).
    pub fn to_device(&mut self, device: tch::Device) {
        self.vs.set_device(device);
        self.norm.to_device(device);
        self.blind_mask = self.blind_mask.as_ref().map(|m| m.to_device(device));
    }

    /// Where the model computes.
    pub fn device(&self) -> tch::Device {
        self.vs.device()
    }

    /// What the model's layers see of a raw observation batch `[B, obs_dim]` (on any device):
    /// on the model's device, normalised by the RunningNorm, in `kind`, with the blind ranges
    /// set to 0.
    pub fn observe(&self, obs: &Tensor, kind: tch::Kind) -> Tensor {
        let x = self.norm.normalize(&obs.to_kind(kind));
        match &self.blind_mask {
            Some(m) => x * m.to_kind(kind),
            None => x,
        }
    }
}

/// Runs the libtorch operations the models use once per process, single-threaded, before the
/// first model exists. libtorch's CPU kernels (MKL's GEMM and vector-math dispatch) set
/// themselves up on first use, and concurrent first uses are not safe: measured, two threads
/// building and stepping FlyGM models at the same time got outputs differing by ~1e-5 in
/// about 3 runs in 100 of the model tests (before this warm-up; none in 120 after).
pub(crate) fn warm_up_kernels() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for kind in [tch::Kind::Float, tch::Kind::Double] {
            let a = Tensor::ones([16, 16], (kind, tch::Device::Cpu)) * 0.3;
            let b = a.mm(&a).tanh().softplus().log().exp().sigmoid().atan().relu().elu();
            let _ = b.layer_norm([16], None::<Tensor>, None::<Tensor>, 1e-5, false).clamp(-1.0, 1.0).sum(kind).double_value(&[]);
        }
    });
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
    Gnn(crate::gnn::GnnConfig),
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

/// libtorch's random generator is process-global: seeding it and drawing from it must not
/// interleave between threads (tests run in parallel threads; a stage could build models in
/// threads). Hold this guard from `tch::manual_seed` until the last draw.
pub fn global_rng_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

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
        (ModelConfig::Gnn(_), Some(g)) => Box::new(crate::gnn::GnnPolicy::new(cfg.clone(), g, norm)?),
        (ModelConfig::Gnn(_), None) => bail!("a GNN policy needs its graph"),
        (ModelConfig::Mlp(_), _) => Box::new(Mlp::new(cfg.clone(), norm)?),
        (ModelConfig::Snn(_), _) => Box::new(Snn::new(cfg.clone(), norm)?),
    })
}

/// The graph folder a FlyGM variant runs on, relative to the connectome and controls stages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Topology {
    /// The `connectome` stage's graph.
    Connectome,
    /// `controls/rewired/`: degree-preserving rewiring (unit weights).
    Rewired,
    /// `controls/erdos_renyi/`: matched node and edge counts (unit weights).
    ErdosRenyi,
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
    Gnn(crate::gnn::GnnLayer),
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
    ("gcn", Variant::Gnn(crate::gnn::GnnLayer::Gcn)),
    ("edgecnn", Variant::Gnn(crate::gnn::GnnLayer::Edgeconv)),
    ("gat", Variant::Gnn(crate::gnn::GnnLayer::Gat)),
    ("sage", Variant::Gnn(crate::gnn::GnnLayer::Sage)),
    ("pna", Variant::Gnn(crate::gnn::GnnLayer::Pna)),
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
