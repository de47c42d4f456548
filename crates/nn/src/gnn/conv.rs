//! The five layers, each `[N, B, F_in] -> [N, B, F_out]` on a [`GnnGraph`], with PyG 2.8's
//! definitions and parameter names (so `state_dict` keys map one to one):
//!
//! ```text
//! GCN      x'_i = Theta^T sum_{j in N(i) u {i}} x_j / sqrt(d_j d_i) + b             (lin, bias)
//! SAGE     x'_i = W_l mean_{j in N(i)} x_j + b_l + W_r x_i                (lin_l, lin_r)
//! GAT      x'_i = sum_{j in N(i) u {i}} alpha_ij Theta x_j + b,
//!          alpha_ij = softmax_j LeakyReLU_0.2(a_s . Theta x_j + a_d . Theta x_i)
//!                                                      (lin, att_src, att_dst, bias)
//! EdgeConv x'_i = max_{j in N(i)} h([x_i, x_j - x_i]), h = Linear-ReLU-Linear   (nn.lins.*)
//! PNA      x'_i = lin(post([x_i, S(A({pre([x_i, x_j])}_j))]))        (pre_nns, post_nns, lin)
//!          A = mean, min, max, std; S = identity, amplification, attenuation
//! ```
//!
//! A node without incoming edges aggregates to 0 (PyG's scatter of an empty segment; for
//! PNA's std, PyG's masking of `sqrt(1e-5)`). Edge-sized tensors are avoided where the algebra
//! allows: the first linear map of EdgeConv's `h` and PNA's `pre` is applied per node and
//! gathered, `W [a || b] = W_a a + W_b b`.

use super::structure::GnnGraph;
use crate::layers::Linear;
use tch::nn::{Init, Path};
use tch::Tensor;

/// `x W^T` for `x` `[.., in]` and `w` `[out, in]`.
fn mm(x: &Tensor, w: &Tensor) -> Tensor {
    x.matmul(&w.tr())
}

/// `W` applied to the node dimension of `x` `[N, B, F]` through the CSR product.
fn propagate(w: &crate::sparse::SparseMatrix, x: &Tensor) -> Tensor {
    let s = x.size();
    w.matmul(&x.reshape([s[0], s[1] * s[2]])).expect("operator and features: shapes checked at build").view([s[0], s[1], s[2]])
}

/// Per-node values `[N, ...]` for each edge's node in `idx` `[E]`.
fn gather(x: &Tensor, idx: &Tensor) -> Tensor {
    x.index_select(0, idx)
}

/// Sums edge values `[E, ...]` into their target nodes `[N, ...]`.
fn scatter_sum(v: &Tensor, dst: &Tensor, n: usize) -> Tensor {
    let mut size = v.size();
    size[0] = n as i64;
    Tensor::zeros(&size, (v.kind(), v.device())).index_add(0, dst, v)
}

/// Max (`amax`) or min (`amin`) of edge values into their target nodes; 0 where a node has none.
fn scatter_extreme(v: &Tensor, dst: &Tensor, n: usize, reduce: &str) -> Tensor {
    let mut size = v.size();
    size[0] = n as i64;
    Tensor::zeros(&size, (v.kind(), v.device())).index_reduce(0, dst, v, reduce, false)
}

/// PyG's `LeakyReLU(negative_slope)`.
fn leaky_relu(x: &Tensor, slope: f64) -> Tensor {
    x.relu() - (-x).relu() * slope
}

/// Graph convolution (Kipf & Welling), PyG `GCNConv`: linear map first, then the normalised
/// propagation, then the bias.
#[derive(Debug)]
pub struct GcnConv {
    /// `lin.weight` `[out, in]` (no bias).
    pub weight: Tensor,
    /// `bias` `[out]`.
    pub bias: Tensor,
}

impl GcnConv {
    /// A layer under `p` with PyG's initialisation (Glorot weight, zero bias).
    pub fn new(p: &Path, f_in: usize, f_out: usize) -> GcnConv {
        GcnConv { weight: (p / "lin").var("weight", &[f_out as i64, f_in as i64], glorot(f_in, f_out)), bias: p.var("bias", &[f_out as i64], Init::Const(0.0)) }
    }

    /// `[N, B, in] -> [N, B, out]`.
    pub fn forward(&self, g: &GnnGraph, x: &Tensor) -> Tensor {
        propagate(&g.gcn, &mm(x, &self.weight)) + &self.bias
    }
}

/// GraphSAGE with mean aggregation and a root weight, PyG `SAGEConv(aggr="mean")`.
#[derive(Debug)]
pub struct SageConv {
    /// `lin_l`: the neighbour mean's map, with its bias.
    pub lin_l: Linear,
    /// `lin_r.weight` `[out, in]`: the root's map (no bias).
    pub lin_r: Tensor,
}

impl SageConv {
    /// A layer under `p` with PyTorch's default initialisation (as PyG's `Linear` "kaiming_uniform").
    pub fn new(p: &Path, f_in: usize, f_out: usize) -> SageConv {
        let lin_l = Linear::new(p / "lin_l", f_in, f_out);
        let bound = 1.0 / (f_in.max(1) as f64).sqrt();
        SageConv { lin_l, lin_r: (p / "lin_r").var("weight", &[f_out as i64, f_in as i64], Init::Uniform { lo: -bound, up: bound }) }
    }

    /// `[N, B, in] -> [N, B, out]`.
    pub fn forward(&self, g: &GnnGraph, x: &Tensor) -> Tensor {
        self.lin_l.forward(&propagate(&g.mean, x)) + mm(x, &self.lin_r)
    }
}

/// Graph attention, one head, PyG `GATConv(heads=1, negative_slope=0.2)` (self-loops added,
/// no dropout).
#[derive(Debug)]
pub struct GatConv {
    /// `lin.weight` `[out, in]` (no bias).
    pub weight: Tensor,
    /// `att_src` `[1, 1, out]`.
    pub att_src: Tensor,
    /// `att_dst` `[1, 1, out]`.
    pub att_dst: Tensor,
    /// `bias` `[out]`.
    pub bias: Tensor,
}

impl GatConv {
    /// A layer under `p` with PyG's initialisation (Glorot weights and attention, zero bias).
    pub fn new(p: &Path, f_in: usize, f_out: usize) -> GatConv {
        GatConv {
            weight: (p / "lin").var("weight", &[f_out as i64, f_in as i64], glorot(f_in, f_out)),
            att_src: p.var("att_src", &[1, 1, f_out as i64], glorot(1, f_out)),
            att_dst: p.var("att_dst", &[1, 1, f_out as i64], glorot(1, f_out)),
            bias: p.var("bias", &[f_out as i64], Init::Const(0.0)),
        }
    }

    /// `[N, B, in] -> [N, B, out]`.
    pub fn forward(&self, g: &GnnGraph, x: &Tensor) -> Tensor {
        let h = mm(x, &self.weight); // [N, B, out]
        let a_s = (&h * &self.att_src).sum_dim_intlist(-1, false, h.kind()); // [N, B]
        let a_d = (&h * &self.att_dst).sum_dim_intlist(-1, false, h.kind());
        let e = leaky_relu(&(gather(&a_s, &g.src_gat) + gather(&a_d, &g.dst_gat)), 0.2); // [E', B]
        // Softmax over each target's incoming edges (PyG: detached max, 1e-16 in the sum).
        let emax = scatter_extreme(&e.detach(), &g.dst_gat, g.n, "amax");
        let ex = (e - gather(&emax, &g.dst_gat)).exp();
        let den = scatter_sum(&ex, &g.dst_gat, g.n);
        let alpha = ex / (gather(&den, &g.dst_gat) + 1e-16);
        scatter_sum(&(gather(&h, &g.src_gat) * alpha.unsqueeze(-1)), &g.dst_gat, g.n) + &self.bias
    }
}

/// Edge convolution (Wang et al.), PyG `EdgeConv(MLP([2 in, out, out], norm=None), aggr="max")`.
#[derive(Debug)]
pub struct EdgeConv {
    /// `nn.lins.0`: `[out, 2 in]`, applied to `[x_i || x_j - x_i]`.
    pub l0: Linear,
    /// `nn.lins.1`: `[out, out]`.
    pub l1: Linear,
    f_in: i64,
}

impl EdgeConv {
    /// A layer under `p` with PyTorch's default initialisation.
    pub fn new(p: &Path, f_in: usize, f_out: usize) -> EdgeConv {
        EdgeConv { l0: Linear::new(p / "nn" / "lins" / 0, 2 * f_in, f_out), l1: Linear::new(p / "nn" / "lins" / 1, f_out, f_out), f_in: f_in as i64 }
    }

    /// `[N, B, in] -> [N, B, out]`.
    pub fn forward(&self, g: &GnnGraph, x: &Tensor) -> Tensor {
        // W [x_i || x_j - x_i] = (W_a - W_b) x_i + W_b x_j: per node, then gathered.
        let wa = self.l0.ws.narrow(1, 0, self.f_in);
        let wb = self.l0.ws.narrow(1, self.f_in, self.f_in);
        let u = mm(x, &(&wa - &wb)) + &self.l0.bs;
        let v = mm(x, &wb);
        let h = self.l1.forward(&(gather(&u, &g.dst) + gather(&v, &g.src)).relu()); // [E, B, out]
        scatter_extreme(&h, &g.dst, g.n, "amax")
    }
}

/// Principal neighbourhood aggregation (Corso et al.), PyG `PNAConv` with aggregators mean,
/// min, max, std, scalers identity, amplification, attenuation, one tower, one pre and one
/// post layer.
#[derive(Debug)]
pub struct PnaConv {
    /// `pre_nns.0.0`: `[in, 2 in]`, applied to `[x_i || x_j]`.
    pub pre: Linear,
    /// `post_nns.0.0`: `[out, 13 in]`, applied to `[x_i || 12 scaled aggregates]`.
    pub post: Linear,
    /// `lin`: `[out, out]`.
    pub lin: Linear,
    f_in: i64,
}

impl PnaConv {
    /// A layer under `p` with PyTorch's default initialisation.
    pub fn new(p: &Path, f_in: usize, f_out: usize) -> PnaConv {
        PnaConv {
            pre: Linear::new(p / "pre_nns" / 0 / 0, 2 * f_in, f_in),
            post: Linear::new(p / "post_nns" / 0 / 0, 13 * f_in, f_out),
            lin: Linear::new(p / "lin", f_out, f_out),
            f_in: f_in as i64,
        }
    }

    /// `[N, B, in] -> [N, B, out]`.
    pub fn forward(&self, g: &GnnGraph, x: &Tensor) -> Tensor {
        let f = self.f_in;
        let wi = self.pre.ws.narrow(1, 0, f);
        let wj = self.pre.ws.narrow(1, f, f);
        let m = gather(&(mm(x, &wi) + &self.pre.bs), &g.dst) + gather(&mm(x, &wj), &g.src); // [E, B, in]
        let deg = g.degree_clamped.view([-1, 1, 1]);
        let mean = scatter_sum(&m, &g.dst, g.n) / &deg;
        let mean_sq = scatter_sum(&(&m * &m), &g.dst, g.n) / &deg;
        let min = scatter_extreme(&m, &g.dst, g.n, "amin");
        let max = scatter_extreme(&m, &g.dst, g.n, "amax");
        let floor = 1e-5f64;
        let std = (&mean_sq - &mean * &mean).clamp_min(floor).sqrt();
        let std = std.masked_fill(&std.le(floor.sqrt()), 0.0);
        let agg = Tensor::cat(&[mean, min, max, std], -1); // [N, B, 4 in]
        let log_deg = (&deg + 1.0).log();
        let amp = &agg * (&log_deg / g.pna_delta);
        let att = &agg * (g.pna_delta / &log_deg);
        let out = Tensor::cat(&[x.shallow_clone(), agg, amp, att], -1); // [N, B, 13 in]
        self.lin.forward(&self.post.forward(&out))
    }
}

/// PyG's Glorot (Xavier) uniform initialisation for a `[fan_out, fan_in]` weight.
fn glorot(fan_in: usize, fan_out: usize) -> Init {
    let a = (6.0 / (fan_in + fan_out).max(1) as f64).sqrt();
    Init::Uniform { lo: -a, up: a }
}
