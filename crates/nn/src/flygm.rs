//! FlyGM, the connectome graph model (paper Sec. 3.1, Alg. 1, App. A), one control step:
//!
//! ```text
//! x~   = ReLU(Enc(RunningNorm(x_t)))                              encoder, d_enc
//! H[Va] <- tanh(W_g [H[Va] || 1 x~^T] + b_g)                      afferent gate
//! repeat K rounds:
//!     M = W H                                                      fixed sparse operator
//!     H[v] <- f_psi([M[v] || eta_v])          (update = replace, Alg. 1)
//!       or H[v] <- H[v] + z (f_psi(..) - H[v]),
//!          z = sigmoid(W_z [M[v] || eta_v || H[v]] + b_z)          (update = gated, App. A)
//! a_t ~ N(mu, sigma),  (mu, sigma) = heads(ReLU-MLP(flatten(H[Ve])))   decoder
//! ```
//!
//! `H` (`[N, B, C]`: neurons x environments x channels) is the recurrent state: it is carried
//! from one control step to the next and cleared (zeros) at the start of an episode. All
//! environments share one sparse product per round: `W` multiplies `H` viewed as `[N, B*C]`,
//! i.e. environments are batched along the channel dimension.
//!
//! Where the paper leaves a choice open, [`FlyGmConfig`] has a parameter (documented with its
//! default in `pipeline.yaml`): the gate's "previous state" is `H[Va]` as
//! left by the previous control step (zeros at an episode's start); the gate is applied once
//! per control step before the K rounds (`inject = once`, Alg. 1) or before every round;
//! `W` is applied once per round; one `f_psi` for the K rounds or one per round
//! ([`PsiWeights`]); the descriptor size `D`; the widths of `f_psi` and of the decoder; `f_psi`'s output non-linearity; the layer initialisation ([`LayerInit`]).
//!
//! Cost: the first layer of `f_psi` and of the gate are computed blockwise
//! (`W1 [M || eta] = W1_M M + W1_eta eta`), so the descriptor term is computed once per neuron
//! and control step, and broadcast over the environments and the K rounds instead of once per
//! (neuron, environment, round). Each `f_psi` layer is one fused linear + bias + activation
//! ([`crate::fused`]; the descriptor term is its per-neuron bias), and `W H` runs on the shim's
//! CSR kernel ([`crate::sparse`]). The state is kept as `[N*B, C]` rows, neuron-major, so
//! `W H` is one sparse product over all environments and `f_psi` one GEMM per layer.

pub use crate::model_config::{FlyGmConfig, Inject, LayerInit, PsiOutput, PsiWeights, Update};
use crate::fused::{linear_act, Act};
use crate::graph::ModelGraph;
use crate::layers::{GaussianHead, Linear};
use crate::policy::{Descriptors, Gaussian, ModelConfig, Policy, PolicyConfig, PolicyCore};
use crate::running_norm::RunningNorm;
use crate::state::NodeState;
use anyhow::{bail, ensure, Result};
use tch::nn::Init;
use tch::{Kind, Tensor};

/// A FlyGM policy on one graph.
pub struct FlyGm {
    core: PolicyCore,
    g: FlyGmConfig,
    graph: ModelGraph,
    aff: Tensor,
    eff: Tensor,
    sc: Tensor,
    enc: Linear,
    gate: Linear,
    eta: Option<Tensor>,
    /// `f_psi`'s layers: one set (tied) or one per round (untied).
    psi: Vec<Vec<Linear>>,
    zgate: Option<Linear>,
    dec: Vec<Linear>,
    head: GaussianHead,
    h: NodeState,
}

impl FlyGm {
    /// Builds the model (parameters from libtorch's current generator state).
    pub fn new(cfg: PolicyConfig, graph: ModelGraph, norm: RunningNorm) -> Result<Self> {
        let ModelConfig::Flygm(g) = &cfg.model else { bail!("FlyGm::new: not a FlyGM config") };
        let g = g.clone();
        ensure!(g.channels > 0 && g.rounds > 0 && g.enc_dim > 0, "FlyGM: channels, rounds and enc_dim must be positive");
        ensure!(cfg.obs_dim > 0 && cfg.act_dim > 0, "FlyGM: obs_dim and act_dim must be positive");
        let (c, n) = (g.channels, graph.n());
        let d = if g.descriptors == Descriptors::None { 0 } else { g.descriptor_dim };
        let core = PolicyCore::new(cfg.clone(), norm);
        let root = core.vs.root();
        let init = g.init;
        let lin = move |p: tch::nn::Path, i: usize, o: usize| match init {
            LayerInit::He => Linear::with_gain(p, i, o, std::f64::consts::SQRT_2),
            LayerInit::Torch => Linear::new(p, i, o),
        };
        let enc = lin(&root / "encoder", cfg.obs_dim, g.enc_dim);
        let gate = lin(&root / "afferent_gate", c + g.enc_dim, c);
        let eta = match g.descriptors {
            Descriptors::None => None,
            Descriptors::PerNeuron => Some(root.var("eta", &[n as i64, d as i64], Init::Randn { mean: 0.0, stdev: 1.0 })),
            Descriptors::PerSuperClass => Some(root.var(
                "eta_super_class",
                &[graph.super_classes.len() as i64, d as i64],
                Init::Randn { mean: 0.0, stdev: 1.0 },
            )),
        };
        // Tied: `f_psi/{layer}` (the names of every earlier checkpoint); untied:
        // `f_psi_round{k}/{layer}`.
        let sets = if g.psi_weights == PsiWeights::Untied { g.rounds } else { 1 };
        let mut psi = Vec::with_capacity(sets);
        for k in 0..sets {
            let p = if g.psi_weights == PsiWeights::Untied { &root / format!("f_psi_round{k}") } else { &root / "f_psi" };
            let mut layers = Vec::new();
            let mut fan_in = c + d;
            for (i, &w) in g.psi_hidden.iter().chain(std::iter::once(&c)).enumerate() {
                layers.push(lin(&p / i, fan_in, w));
                fan_in = w;
            }
            psi.push(layers);
        }
        let zgate = (g.update == Update::Gated).then(|| Linear::new(&root / "update_gate", c + d + c, c));
        let mut dec = Vec::new();
        let mut fan_in = graph.efferent.len() * c;
        for (i, &w) in g.dec_hidden.iter().enumerate() {
            dec.push(lin(&root / "decoder" / i, fan_in, w));
            fan_in = w;
        }
        let head = GaussianHead::new(&root / "head", fan_in, cfg.act_dim, cfg.min_std);
        Ok(FlyGm {
            aff: Tensor::from_slice(&graph.afferent),
            eff: Tensor::from_slice(&graph.efferent),
            sc: Tensor::from_slice(&graph.super_class),
            core,
            g,
            graph,
            enc,
            gate,
            eta,
            psi,
            zgate,
            dec,
            head,
            h: NodeState::default(),
        })
    }

    /// Converts parameters and `W` to `f64` (for the finite-difference gradient check).
    pub fn to_double(&mut self) {
        self.core.vs.double();
        self.graph.w = self.graph.w.to_kind(Kind::Double);
        self.h.clear();
    }

    /// The graph the model runs on.
    pub fn graph(&self) -> &ModelGraph {
        &self.graph
    }

    fn descriptor_dim(&self) -> usize {
        if self.eta.is_some() { self.g.descriptor_dim } else { 0 }
    }

    /// `eta` per neuron, `[N, D]` (gathered from the super_class table when shared).
    fn eta_per_neuron(&self) -> Option<Tensor> {
        self.eta.as_ref().map(|e| match self.g.descriptors {
            Descriptors::PerSuperClass => e.index_select(0, &self.sc),
            _ => e.shallow_clone(),
        })
    }

    /// The afferent gate: `H[Va] <- tanh(W_g [H[Va] || x~] + b_g)`; `gx` = `W_g,x x~ + b_g` `[B, C]`.
    fn inject(&self, h: &Tensor, gx: &Tensor) -> Tensor {
        crate::layers::inject_afferent(h, &self.aff, &self.gate, gx, self.g.channels)
    }

    /// One round: `M = W H`, then the per-neuron update with `f_psi` set `psi` (its first layer
    /// as `t`); `h` and the result are `[N*B, C]` (neuron-major: row `v * B + e` is neuron `v` in
    /// environment `e`).
    fn round(&self, h: &Tensor, n: i64, b: i64, psi: &[Linear], t: &PsiTerms, zgate: &Option<(Tensor, Tensor, Tensor)>) -> Tensor {
        let c = self.g.channels as i64;
        let m = self.graph.w.matmul(&h.view([n, b * c])).expect("W H: shapes checked at build").view([n * b, c]);
        // f_psi, each layer one fused linear + bias + activation; the first layer's bias is
        // the per-neuron descriptor term (shared by the neuron's B rows).
        let out_act = if self.g.psi_output == PsiOutput::Tanh { Act::Tanh } else { Act::Identity };
        let last = psi.len() - 1;
        let fused = |x: &Tensor, w: &Tensor, bias: &Tensor, group: i64, act: Act| {
            linear_act(x, w, bias, group as usize, act).expect("f_psi: shapes checked at build")
        };
        let mut cand = fused(&m, &t.wm, &t.bias, t.group, if last == 0 { out_act } else { Act::Relu });
        for (i, l) in psi.iter().enumerate().skip(1) {
            cand = fused(&cand, &l.ws, &l.bs, 1, if i == last { out_act } else { Act::Relu });
        }
        match zgate {
            Some((bias, wm, wh)) => {
                let zl = (bias.addmm(&m, &wm.tr()) + h.matmul(&wh.tr())).sigmoid();
                h + zl * (cand - h)
            }
            None => cand,
        }
    }
}

/// What one `f_psi` set's first layer keeps fixed over the rounds of a control step that use
/// it: the bias (descriptor term + bias, `[N, h0]` with `group` = B rows per neuron, or the plain
/// bias `[h0]` without descriptors) and its weight block applied to `M` (a view, so autograd
/// sums its gradient once per step).
struct PsiTerms {
    bias: Tensor,
    group: i64,
    wm: Tensor,
}

impl Policy for FlyGm {
    fn step(&mut self, obs: &Tensor) -> Gaussian {
        let kind = self.enc.ws.kind();
        let b = obs.size()[0];
        let (n, c) = (self.graph.n() as i64, self.g.channels as i64);
        let x = self.core.observe(obs, kind);
        let xe = self.enc.forward(&x).relu();
        let gx = self.gate.part(&xe, c as usize, self.g.enc_dim) + &self.gate.bs;
        let d = self.descriptor_dim();
        let eta = self.eta_per_neuron();
        // Descriptor term + bias `[N, w]`, repeated for the B environments (`[N*B, w]`).
        let per_env = |t: Tensor| {
            let w = t.size()[1];
            t.unsqueeze(1).expand([n, b, w], false).reshape([n * b, w])
        };
        let cu = c as usize;
        let terms: Vec<PsiTerms> = self
            .psi
            .iter()
            .map(|set| {
                let (bias, group) = match &eta {
                    Some(e) => (set[0].part(e, cu, d) + &set[0].bs, b),
                    None => (set[0].bs.shallow_clone(), 1),
                };
                PsiTerms { bias, group, wm: set[0].ws.narrow(1, 0, c) }
            })
            .collect();
        // The update gate's bias (`[N*B, C]` or `[C]`) and weight blocks for `M` and `H`.
        let zgate = self.zgate.as_ref().map(|zg| {
            let bias = match &eta {
                Some(e) => per_env(zg.part(e, cu, d) + &zg.bs),
                None => zg.bs.shallow_clone(),
            };
            (bias, zg.ws.narrow(1, 0, c), zg.ws.narrow(1, c + d as i64, c))
        });
        let mut h = self.h.current(n, b, c, kind, self.core.device());
        for k in 0..self.g.rounds {
            if k == 0 || self.g.inject == Inject::EveryRound {
                h = self.inject(&h, &gx);
            }
            let set = k.min(self.psi.len() - 1);
            h = self.round(&h.view([n * b, c]), n, b, &self.psi[set], &terms[set], &zgate).view([n, b, c]);
        }
        let out = crate::layers::decode_efferent(&h, &self.eff, &self.dec, &self.head);
        self.h.keep(h);
        out
    }

    fn to_device(&mut self, device: tch::Device) {
        self.core.to_device(device);
        self.graph.w = self.graph.w.to_device(device);
        for t in [&mut self.aff, &mut self.eff, &mut self.sc] {
            *t = t.to_device(device);
        }
        self.h.clear();
    }

    crate::state::node_state_policy!(channels: g.channels);
}
