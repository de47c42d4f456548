//! A linear layer fused with its bias and activation, `Y = act(X W^T + bias)`, as one libtorch
//! custom autograd function (the C++ shim, `csrc/linear_act.cpp`) on register-blocked kernels:
//! a tile of rows keeps its accumulators in registers over the whole inner dimension, starting
//! from the bias, and is stored once, after the activation; the backward per block of 128 rows
//! (`dPre = dY * act'(Y)`, `dX = dPre W`, the block's `dPre^T X` and bias sums, the blocks
//! added in order). No pre-activation or `dPre` tensor is ever materialised at full size and no
//! pass over the rows is added for the bias or the activation. The bias may be one row per
//! group of consecutive rows: FlyGM's per-neuron descriptor term, broadcast over the
//! environments of its neuron.
//!
//! Each output element is summed in one fixed order, so the kernels of the two FMA levels
//! (AVX-512 and AVX2) give the same bits, and the thread count does not change them.

use crate::shim::from_shim;
use anyhow::{ensure, Result};
use std::ffi::c_char;
use tch::Tensor;
use torch_sys::C_tensor;

extern "C" {
    fn flypipe_linear_act(
        x: *const C_tensor,
        w: *const C_tensor,
        bias: *const C_tensor,
        group: i64,
        act: i64,
        err: *mut *mut c_char,
    ) -> *mut C_tensor;
    fn flypipe_linear_act_force(isa: *const c_char) -> i32;
    fn flypipe_linear_act_isa() -> *const c_char;
}

/// Makes this thread's fused layers run the kernels of one instruction-set level (`avx512f`,
/// `fma`, `default`), or the one picked at load time (`None`): false, and nothing changed, when
/// this CPU lacks the level or the name is unknown. For the tests and the benchmarks.
pub fn force_kernel(isa: Option<&str>) -> bool {
    let Ok(name) = std::ffi::CString::new(isa.unwrap_or("")) else { return false };
    // SAFETY: a NUL-terminated string that outlives the call.
    unsafe { flypipe_linear_act_force(name.as_ptr()) == 0 }
}

/// The instruction-set level of this thread's fused-layer kernels.
pub fn kernel_isa() -> &'static str {
    // SAFETY: the shim returns a static NUL-terminated string.
    unsafe { std::ffi::CStr::from_ptr(flypipe_linear_act_isa()) }.to_str().unwrap_or("?")
}

/// The activation after the fused linear layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Act {
    /// None.
    Identity,
    /// `max(0, x)`.
    Relu,
    /// `tanh(x)`.
    Tanh,
}

/// `act(x w^T + bias)` for `x` `[R, I]` and `w` `[O, I]` (any strides, e.g. a column block of a
/// wider weight); `bias` is `[O]` for every row, or `[R / group, O]` with row `r` using row
/// `r / group`. Differentiable with respect to `x`, `w` and `bias`. The fused kernel runs on
/// the CPU (`f32` / `f64`); on another device the same function is composed from libtorch's
/// operations ([`linear_act_unfused`]).
pub fn linear_act(x: &Tensor, w: &Tensor, bias: &Tensor, group: usize, act: Act) -> Result<Tensor> {
    ensure!(group > 0, "linear_act: group must be positive");
    if x.device() != tch::Device::Cpu {
        return linear_act_unfused(x, w, bias, group, act);
    }
    let act = match act {
        Act::Identity => 0,
        Act::Relu => 1,
        Act::Tanh => 2,
    };
    let mut err: *mut c_char = std::ptr::null_mut();
    // SAFETY: the three pointers are live tch tensors borrowed for the call; `from_shim` takes
    // ownership of what the shim returns.
    unsafe {
        let out = flypipe_linear_act(x.as_ptr(), w.as_ptr(), bias.as_ptr(), group as i64, act, &mut err);
        from_shim(out, err, "linear_act")
    }
}

/// [`linear_act`] composed from libtorch's operations (what autograd builds for `linear`, the
/// bias broadcast over each group of rows, then the activation): any device, same result up to
/// rounding.
pub fn linear_act_unfused(x: &Tensor, w: &Tensor, bias: &Tensor, group: usize, act: Act) -> Result<Tensor> {
    ensure!(group > 0, "linear_act: group must be positive");
    let (xs, ws) = (x.size(), w.size());
    ensure!(xs.len() == 2 && ws.len() == 2 && xs[1] == ws[1], "linear_act: X is {xs:?}, W is {ws:?}");
    let pre = x.matmul(&w.tr());
    let pre = if bias.dim() == 2 {
        let (r, o, g) = (xs[0], ws[0], group as i64);
        ensure!(bias.size()[0] * g == r && bias.size()[1] == o, "linear_act: bias {:?} for {r} rows in groups of {g}", bias.size());
        (pre.view([r / g, g, o]) + bias.unsqueeze(1)).view([r, o])
    } else {
        pre + bias
    };
    Ok(match act {
        Act::Identity => pre,
        Act::Relu => pre.relu(),
        Act::Tanh => pre.tanh(),
    })
}
