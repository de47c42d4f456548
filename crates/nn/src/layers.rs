//! The two small building blocks every model uses: a linear layer with PyTorch's default
//! initialisation (`nn.Linear`: weight and bias uniform in `±1/sqrt(fan_in)`), which can be
//! applied to one slice of its input columns (so `W [a || b]` is computed as `W_a a + W_b b`
//! without materialising the concatenation), and a Gaussian head.

use tch::nn::{Init, Path};
use tch::Tensor;

/// `y = x W^T + b`, weight `[out, in]`, PyTorch's default init.
#[derive(Debug)]
pub struct Linear {
    /// `[out, in]`.
    pub ws: Tensor,
    /// `[out]`.
    pub bs: Tensor,
}

impl Linear {
    /// A new layer under `p` (`p.weight`, `p.bias`).
    pub fn new(p: Path, fan_in: usize, out: usize) -> Linear {
        let bound = 1.0 / (fan_in.max(1) as f64).sqrt();
        let init = Init::Uniform { lo: -bound, up: bound };
        Linear { ws: p.var("weight", &[out as i64, fan_in as i64], init), bs: p.var("bias", &[out as i64], init) }
    }

    /// A layer whose weights have standard deviation `gain / sqrt(fan_in)` (uniform; bias
    /// zero): `gain = sqrt(2)` is He initialisation for a ReLU layer, `1` keeps the variance
    /// of a linear map (PyTorch's default corresponds to `1/sqrt(3)` with a non-zero bias).
    pub fn with_gain(p: Path, fan_in: usize, out: usize, gain: f64) -> Linear {
        let bound = gain * (3.0 / fan_in.max(1) as f64).sqrt();
        Linear {
            ws: p.var("weight", &[out as i64, fan_in as i64], Init::Uniform { lo: -bound, up: bound }),
            bs: p.var("bias", &[out as i64], Init::Const(0.0)),
        }
    }

    /// `x W^T + b` for `x` of shape `[.., in]` (libtorch's `linear`: one GEMM that starts from
    /// the bias).
    pub fn forward(&self, x: &Tensor) -> Tensor {
        x.linear(&self.ws, Some(&self.bs))
    }

    /// `x W[:, a..a+len]^T` (no bias): the contribution of one block of the input columns.
    pub fn part(&self, x: &Tensor, a: usize, len: usize) -> Tensor {
        x.matmul(&self.ws.narrow(1, a as i64, len as i64).tr())
    }
}

/// `LayerNorm` over the last dimension with a learned gain and bias (PyTorch's defaults:
/// gain 1, bias 0, eps 1e-5).
#[derive(Debug)]
pub struct LayerNorm {
    gain: Tensor,
    bias: Tensor,
    dim: i64,
}

impl LayerNorm {
    /// A new layer under `p` (`p.weight`, `p.bias`).
    pub fn new(p: Path, dim: usize) -> LayerNorm {
        LayerNorm { gain: p.var("weight", &[dim as i64], Init::Const(1.0)), bias: p.var("bias", &[dim as i64], Init::Const(0.0)), dim: dim as i64 }
    }

    /// Normalises the last dimension.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        x.layer_norm([self.dim], Some(&self.gain), Some(&self.bias), 1e-5, false)
    }
}

/// The Gaussian policy head every model ends in: a linear mean and a softplus standard
/// deviation (paper App. A: "outputting action means and standard deviations via linear and
/// softplus heads"), plus a floor `min_std` (our choice) so `log sigma` stays finite.
#[derive(Debug)]
pub struct GaussianHead {
    mean: Linear,
    std: Linear,
    min_std: f64,
}

impl GaussianHead {
    /// Heads `p.mean` and `p.std` from `fan_in` features to `act_dim` actions.
    pub fn new(p: Path, fan_in: usize, act_dim: usize, min_std: f64) -> Self {
        GaussianHead { mean: Linear::new(&p / "mean", fan_in, act_dim), std: Linear::new(&p / "std", fan_in, act_dim), min_std }
    }

    /// `(mean, std)` for features `x` of shape `[B, fan_in]`.
    pub fn forward(&self, x: &Tensor) -> (Tensor, Tensor) {
        (self.mean.forward(x), self.std.forward(x).softplus() + self.min_std)
    }
}

/// The efferent read-out of a graph model (FlyGM, the standard GNNs): the efferent rows of `h`
/// (`[N, B, C]`, indices `eff`) flattened per environment, through the ReLU decoder `dec`, into
/// the Gaussian head.
pub fn decode_efferent(h: &Tensor, eff: &Tensor, dec: &[Linear], head: &GaussianHead) -> crate::gaussian::Gaussian {
    let s = h.size();
    let ne = eff.size()[0];
    let mut y = h.index_select(0, eff).permute([1, 0, 2]).reshape([s[1], ne * s[2]]);
    for l in dec {
        y = l.forward(&y).relu();
    }
    let (mean, std) = head.forward(&y);
    crate::gaussian::Gaussian { mean, std }
}

/// The afferent gate of a graph model: `H[Va] <- tanh(W_g [H[Va] || x~] + b_g)`, where
/// `gx = W_g,x x~ + b_g` (`[B, C]`) is computed once per step and `c` is the channel count.
pub fn inject_afferent(h: &Tensor, aff: &Tensor, gate: &Linear, gx: &Tensor, c: usize) -> Tensor {
    let ha = h.index_select(0, aff);
    let ga = (gate.part(&ha, 0, c) + gx.unsqueeze(0)).tanh();
    h.index_copy(0, aff, &ga)
}
