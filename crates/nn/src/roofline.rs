//! The arithmetic and memory traffic of one FlyGM training update, counted from the model's
//! shapes (the roofline benchmark, `benches/roofline.rs`, divides them by measured times).
//!
//! One update runs `steps` control steps for `batch` environments forward, then backward through
//! all of them. Per control step (Alg. 1, [`crate::flygm`]): the encoder, the afferent gate,
//! `rounds` rounds of the sparse product `M = W H` and of `f_psi` over every neuron and
//! environment, and the decoder and Gaussian head on the efferent neurons. FLOPs count a
//! multiply-add as 2; element-wise activations, the bias adds and index copies are not counted
//! (they are traffic, not arithmetic). Backward: a dense layer costs twice its forward (`dX` and
//! `dW`); the sparse product once (`dH = W^T G` only: `W` is fixed).
//!
//! Bytes are the compulsory traffic of each call with `f32` values and `i32` indices: every
//! operand read once and every result written once, as if nothing stayed in cache from one call
//! to the next. On graphs whose state fits in the last-level cache the real traffic to memory is
//! lower, so the bandwidth bound is a bound, not a prediction.

use std::ffi::{c_char, CStr};

extern "C" {
    fn flypipe_kernel_clock(ns: *mut i64, calls: *mut i64);
    fn flypipe_spmm_isa() -> *const c_char;
    fn flypipe_tanh_f32_isa(isa: *const c_char, y: *mut f32, n: i64) -> i32;
}

/// Wall time and calls of one kernel of the C++ shim.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KernelTime {
    /// Seconds spent inside the kernel (all threads' calls, wall time of each call).
    pub seconds: f64,
    /// Calls.
    pub calls: u64,
}

/// The time spent in the shim's custom autograd functions since the last [`take_kernel_times`]
/// (process-wide): the sparse product `W H` forward and backward, and the fused linear layer
/// ([`crate::fused`]) forward and backward.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KernelTimes {
    /// `W H` ([`crate::SparseMatrix::matmul`]).
    pub sparse_fwd: KernelTime,
    /// `W^T G`, its backward.
    pub sparse_bwd: KernelTime,
    /// `act(X W^T + b)` ([`crate::fused::linear_act`] on the CPU).
    pub linear_fwd: KernelTime,
    /// Its backward.
    pub linear_bwd: KernelTime,
}

/// Reads the kernel clock and starts it again from zero.
pub fn take_kernel_times() -> KernelTimes {
    let (mut ns, mut calls) = ([0i64; 4], [0i64; 4]);
    // SAFETY: two arrays of 4, as the shim writes.
    unsafe { flypipe_kernel_clock(ns.as_mut_ptr(), calls.as_mut_ptr()) };
    let k = |i: usize| KernelTime { seconds: ns[i] as f64 * 1e-9, calls: calls[i] as u64 };
    KernelTimes { sparse_fwd: k(0), sparse_bwd: k(1), linear_fwd: k(2), linear_bwd: k(3) }
}

/// The instruction-set level of the sparse kernel this process runs (`avx512f`, `fma` or
/// `default`; picked at load time by the rule of the `cpu_isa` environment fact).
pub fn sparse_kernel_isa() -> &'static str {
    // SAFETY: the shim returns a pointer to a static NUL-terminated string.
    unsafe { CStr::from_ptr(flypipe_spmm_isa()) }.to_str().unwrap_or("?")
}

/// `tanh` of `y` in place by the fused layer's f32 kernel of the named instruction-set level
/// (`avx512f`, `fma`, `default`), not necessarily the one the CPU picked at load time: `false`
/// (and `y` untouched) where this CPU lacks that level or the name is unknown. For the tests
/// that compare the levels' bits.
pub fn tanh_f32_with(isa: &str, y: &mut [f32]) -> bool {
    let Ok(name) = std::ffi::CString::new(isa) else { return false };
    // SAFETY: `name` is NUL-terminated and `y` is `y.len()` writable floats.
    unsafe { flypipe_tanh_f32_isa(name.as_ptr(), y.as_mut_ptr(), y.len() as i64) == 0 }
}

/// The sizes that fix one FlyGM training update's cost.
#[derive(Debug, Clone, PartialEq)]
pub struct FlyGmShape {
    /// Neurons `N`.
    pub neurons: usize,
    /// Stored entries of `W`.
    pub edges: usize,
    /// Afferent neurons `|V_a|`.
    pub afferent: usize,
    /// Efferent neurons `|V_e|`.
    pub efferent: usize,
    /// Observation size.
    pub obs: usize,
    /// Action size (the head outputs mean and std: 2 x act).
    pub act: usize,
    /// Node channels `C`.
    pub channels: usize,
    /// Message-passing rounds `K` per control step.
    pub rounds: usize,
    /// Encoder width `d_enc`.
    pub enc_dim: usize,
    /// Descriptor size `D` (0: no descriptors).
    pub descriptor_dim: usize,
    /// Hidden widths of `f_psi`.
    pub psi_hidden: Vec<usize>,
    /// Hidden widths of the decoder.
    pub dec_hidden: Vec<usize>,
    /// Environments (sequences) per update `B`.
    pub batch: usize,
    /// Control steps per sequence `T`.
    pub steps: usize,
    /// Trainable parameters (for the optimizer's traffic).
    pub params: usize,
}

/// One part of the update: what it computes and moves, over the whole update.
#[derive(Debug, Clone, PartialEq)]
pub struct PartCost {
    /// Which part (`sparse_fwd`, `sparse_bwd`, `f_psi_fwd`, `f_psi_bwd`, `rest_fwd`,
    /// `rest_bwd`, `optimizer`).
    pub name: &'static str,
    /// Floating-point operations (multiply-add = 2).
    pub flops: f64,
    /// Compulsory bytes moved.
    pub bytes: f64,
    /// How many calls of the part's kernel the update makes (0 for the optimizer's one pass).
    pub calls: usize,
}

impl PartCost {
    /// FLOPs per byte.
    pub fn intensity(&self) -> f64 {
        if self.bytes > 0.0 { self.flops / self.bytes } else { f64::INFINITY }
    }
}

const F: f64 = 4.0; // bytes per f32 value or i32 index

/// A dense layer `[rows, i] -> [rows, o]`: (forward FLOPs, forward bytes, backward FLOPs,
/// backward bytes). Backward reads dY, Y (for the activation's derivative), X and W, writes dX
/// and dW.
fn dense(rows: usize, i: usize, o: usize) -> (f64, f64, f64, f64) {
    let (r, i, o) = (rows as f64, i as f64, o as f64);
    let fwd = 2.0 * r * i * o;
    let fwd_bytes = F * (r * i + i * o + o + r * o);
    let bwd = 2.0 * fwd;
    let bwd_bytes = F * (2.0 * r * o + r * i + i * o + r * i + i * o + o);
    (fwd, fwd_bytes, bwd, bwd_bytes)
}

/// The parts of one FlyGM training update (see the module documentation for what is counted).
pub fn flygm_update(s: &FlyGmShape) -> Vec<PartCost> {
    let (n, b, c, k, t) = (s.neurons, s.batch, s.channels, s.rounds, s.steps);
    let calls = t * k;
    let cols = (b * c) as f64;
    // Sparse product, per call: 2 nnz (B C) FLOPs; reads W (values, column indices, row
    // pointers) and H, writes M.
    let sp_flops = 2.0 * s.edges as f64 * cols;
    let sp_bytes = F * (2.0 * s.edges as f64 + (n + 1) as f64 + 2.0 * n as f64 * cols);
    // f_psi: its layers over N B rows; the descriptor term is computed once per step (in rest).
    let rows = n * b;
    let (mut pf, mut pfb, mut pb, mut pbb) = (0.0, 0.0, 0.0, 0.0);
    let mut fan_in = c;
    for &w in s.psi_hidden.iter().chain(std::iter::once(&c)) {
        let (a, bb, cc, d) = dense(rows, fan_in, w);
        (pf, pfb, pb, pbb) = (pf + a, pfb + bb, pb + cc, pbb + d);
        fan_in = w;
    }
    // The rest, per control step: encoder, the gate's two blocks, the descriptor term of
    // f_psi's first layer, decoder and head.
    let mut rest: Vec<(usize, usize, usize)> = vec![(b, s.obs, s.enc_dim), (b, s.enc_dim, c), (s.afferent * b, c, c)];
    if s.descriptor_dim > 0 {
        rest.push((n, s.descriptor_dim, *s.psi_hidden.first().unwrap_or(&c)));
    }
    let mut fan_in = s.efferent * c;
    for &w in &s.dec_hidden {
        rest.push((b, fan_in, w));
        fan_in = w;
    }
    rest.push((b, fan_in, 2 * s.act));
    let (mut rf, mut rfb, mut rb, mut rbb) = (0.0, 0.0, 0.0, 0.0);
    for &(r, i, o) in &rest {
        let (a, bb, cc, d) = dense(r, i, o);
        (rf, rfb, rb, rbb) = (rf + a, rfb + bb, rb + cc, rbb + d);
    }
    let tf = t as f64;
    let kf = calls as f64;
    vec![
        PartCost { name: "sparse_fwd", flops: kf * sp_flops, bytes: kf * sp_bytes, calls },
        PartCost { name: "sparse_bwd", flops: kf * sp_flops, bytes: kf * sp_bytes, calls },
        PartCost { name: "f_psi_fwd", flops: kf * pf, bytes: kf * pfb, calls },
        PartCost { name: "f_psi_bwd", flops: kf * pb, bytes: kf * pbb, calls },
        PartCost { name: "rest_fwd", flops: tf * rf, bytes: tf * rfb, calls: t },
        PartCost { name: "rest_bwd", flops: tf * rb, bytes: tf * rbb, calls: t },
        // AdamW: ~ 11 FLOPs per parameter; reads parameter, gradient, two moments, writes three.
        PartCost { name: "optimizer", flops: 11.0 * s.params as f64, bytes: F * 7.0 * s.params as f64, calls: 1 },
    ]
}

/// Trainable parameters of a FlyGM with these shapes and per-neuron descriptors (`D` values per
/// neuron; 0 = none), tied `f_psi`, replace update.
pub fn flygm_params(s: &FlyGmShape) -> usize {
    let lin = |i: usize, o: usize| i * o + o;
    let c = s.channels;
    let mut p = lin(s.obs, s.enc_dim) + lin(c + s.enc_dim, c) + s.neurons * s.descriptor_dim;
    let mut fan_in = c + s.descriptor_dim;
    for &w in s.psi_hidden.iter().chain(std::iter::once(&c)) {
        p += lin(fan_in, w);
        fan_in = w;
    }
    let mut fan_in = s.efferent * c;
    for &w in &s.dec_hidden {
        p += lin(fan_in, w);
        fan_in = w;
    }
    p + 2 * lin(fan_in, s.act)
}

/// The time a part needs at best on a machine with `gflops` (FLOP/s / 1e9) and `gbs`
/// (bytes/s / 1e9): the larger of its arithmetic and its traffic time, in seconds, and which of
/// the two it is (`"compute"` or `"memory"`).
pub fn bound(p: &PartCost, gflops: f64, gbs: f64) -> (f64, &'static str) {
    let tc = p.flops / (gflops * 1e9);
    let tm = p.bytes / (gbs * 1e9);
    if tc >= tm { (tc, "compute") } else { (tm, "memory") }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape() -> FlyGmShape {
        FlyGmShape {
            neurons: 10,
            edges: 30,
            afferent: 2,
            efferent: 3,
            obs: 5,
            act: 4,
            channels: 2,
            rounds: 3,
            enc_dim: 6,
            descriptor_dim: 0,
            psi_hidden: vec![7],
            dec_hidden: vec![8],
            batch: 4,
            steps: 5,
            params: 100,
        }
    }

    #[test]
    fn counts_by_hand() {
        let p = flygm_update(&shape());
        let get = |n: &str| p.iter().find(|x| x.name == n).unwrap().clone();
        // 15 calls of W [10 x 10, 30 entries] times H [10, 4 x 2].
        assert_eq!(get("sparse_fwd").flops, 15.0 * 2.0 * 30.0 * 8.0);
        assert_eq!(get("sparse_fwd").bytes, 15.0 * 4.0 * (60.0 + 11.0 + 2.0 * 10.0 * 8.0));
        assert_eq!(get("sparse_bwd").flops, get("sparse_fwd").flops);
        // f_psi over 40 rows: 2 -> 7 -> 2.
        assert_eq!(get("f_psi_fwd").flops, 15.0 * 2.0 * 40.0 * (2.0 * 7.0 + 7.0 * 2.0));
        assert_eq!(get("f_psi_bwd").flops, 2.0 * get("f_psi_fwd").flops);
        // Per step: encoder 4x5x6, gate 4x6x2 and 8x2x2 (two afferents x 4 envs), decoder 4x6x8, head 4x8x8.
        let per_step = 2.0 * (4.0 * 5.0 * 6.0 + 4.0 * 6.0 * 2.0 + 8.0 * 2.0 * 2.0 + 4.0 * 6.0 * 8.0 + 4.0 * 8.0 * 8.0);
        assert_eq!(get("rest_fwd").flops, 5.0 * per_step);
        assert_eq!(get("optimizer").bytes, 2800.0);
    }

    #[test]
    fn descriptors_add_their_term_once_per_step() {
        let mut s = shape();
        let without = flygm_update(&s);
        s.descriptor_dim = 3;
        let with = flygm_update(&s);
        let rest = |v: &[PartCost]| v.iter().find(|x| x.name == "rest_fwd").unwrap().flops;
        assert_eq!(rest(&with) - rest(&without), 5.0 * 2.0 * 10.0 * 3.0 * 7.0);
    }

    #[test]
    fn the_bound_is_the_slower_limit() {
        let p = PartCost { name: "x", flops: 1e9, bytes: 1e9, calls: 1 };
        assert_eq!(bound(&p, 10.0, 100.0), (0.1, "compute"));
        assert_eq!(bound(&p, 100.0, 10.0), (0.1, "memory"));
        assert!((p.intensity() - 1.0).abs() < 1e-12);
    }
}
