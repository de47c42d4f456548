//! The fused linear + bias + activation layer against the same computation in plain libtorch
//! ops (forward and every gradient), for each activation, a shared and a per-group bias, and
//! row counts below, at and across the kernels' row tiles and the backward's 128-row blocks
//! (and groups that do not divide 128, or exceed it); its bits on every FMA kernel and at 1 and
//! 2 threads; and the unfused composition that runs on other devices against the same
//! reference, on the CPU.

use flypipe_nn::fused::{linear_act, linear_act_unfused, Act};
use tch::{Device, Kind, Tensor};

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).abs().max().double_value(&[])
}

fn reference(x: &Tensor, w: &Tensor, bias: &Tensor, group: i64, act: Act) -> Tensor {
    let r = x.size()[0];
    let b = if bias.dim() == 2 { bias.unsqueeze(1).expand([r / group, group, bias.size()[1]], false).reshape([r, -1]) } else { bias.shallow_clone() };
    let pre = x.matmul(&w.tr()) + b;
    match act {
        Act::Identity => pre,
        Act::Relu => pre.relu(),
        Act::Tanh => pre.tanh(),
    }
}

#[test]
fn fused_layer_equals_linear_then_activation_with_gradients() {
    tch::manual_seed(2);
    for kind in [Kind::Float, Kind::Double] {
        let tol = if kind == Kind::Float { 2e-4 } else { 1e-10 };
        for (rows, group) in [(5i64, 1i64), (24, 8), (129, 3), (400, 200), (2048, 1), (2048, 4), (5000, 8), (4100, 1)] {
            for act in [Act::Identity, Act::Relu, Act::Tanh] {
                for per_group in [false, true] {
                    let (i, o) = (12i64, 7i64);
                    let x0 = Tensor::randn([rows, i], (kind, Device::Cpu));
                    // A column block of a wider weight, as FlyGM passes it (non-contiguous).
                    let wide = Tensor::randn([o, i + 3], (kind, Device::Cpu)).set_requires_grad(true);
                    let b0 = if per_group { Tensor::randn([rows / group, o], (kind, Device::Cpu)) } else { Tensor::randn([o], (kind, Device::Cpu)) };
                    let probe = Tensor::randn([rows, o], (kind, Device::Cpu));
                    let run = |mode: u8| {
                        let x = x0.copy().set_requires_grad(true);
                        let b = b0.copy().set_requires_grad(true);
                        let w = wide.narrow(1, 0, i);
                        let g = if per_group { group } else { 1 };
                        let y = match mode {
                            0 => linear_act(&x, &w, &b, g as usize, act).unwrap(),
                            1 => linear_act_unfused(&x, &w, &b, g as usize, act).unwrap(),
                            _ => reference(&x, &w, &b, g, act),
                        };
                        let _ = wide.grad().defined().then(|| wide.grad().zero_());
                        (&y * &probe).sum(kind).backward();
                        (y.detach(), x.grad(), wide.grad().copy(), b.grad())
                    };
                    let (yf, gxf, gwf, gbf) = run(0);
                    let (yu, gxu, gwu, gbu) = run(1);
                    let (yr, gxr, gwr, gbr) = run(2);
                    let what = format!("{kind:?} rows {rows} group {group} {act:?} per_group {per_group}");
                    let scale = |t: &Tensor| 1.0 + t.abs().max().double_value(&[]);
                    assert!(max_abs_diff(&yf, &yr) < tol * scale(&yr), "{what}: forward");
                    assert!(max_abs_diff(&gxf, &gxr) < tol * scale(&gxr), "{what}: dX");
                    assert!(max_abs_diff(&gwf, &gwr) < tol * scale(&gwr), "{what}: dW");
                    assert!(max_abs_diff(&gbf, &gbr) < tol * scale(&gbr), "{what}: dbias");
                    assert_eq!(gwf.narrow(1, i, 3).abs().max().double_value(&[]), 0.0, "{what}: gradient outside the block");
                    for (u, r, part) in [(&yu, &yr, "forward"), (&gxu, &gxr, "dX"), (&gwu, &gwr, "dW"), (&gbu, &gbr, "dbias")] {
                        assert!(max_abs_diff(u, r) < tol * scale(r), "{what}: unfused {part}");
                    }
                }
            }
        }
    }
}

#[test]
fn fused_layer_rejects_shapes_that_do_not_fit() {
    let x = Tensor::zeros([6, 4], (Kind::Float, Device::Cpu));
    let w = Tensor::zeros([3, 4], (Kind::Float, Device::Cpu));
    assert!(linear_act(&x, &w, &Tensor::zeros([3], (Kind::Float, Device::Cpu)), 1, Act::Relu).is_ok());
    assert!(linear_act(&x, &w, &Tensor::zeros([2], (Kind::Float, Device::Cpu)), 1, Act::Relu).is_err(), "bias width");
    assert!(linear_act(&x, &w, &Tensor::zeros([4, 3], (Kind::Float, Device::Cpu)), 2, Act::Relu).is_err(), "groups do not cover the rows");
    assert!(linear_act(&x, &Tensor::zeros([3, 5], (Kind::Float, Device::Cpu)), &Tensor::zeros([3], (Kind::Float, Device::Cpu)), 1, Act::Relu).is_err(), "W's width");
    assert!(linear_act(&x, &w, &Tensor::zeros([3], (Kind::Float, Device::Cpu)), 0, Act::Relu).is_err(), "group 0");
    assert!(linear_act_unfused(&x, &w, &Tensor::zeros([4, 3], (Kind::Float, Device::Cpu)), 2, Act::Relu).is_err(), "unfused: groups do not cover the rows");
    assert!(linear_act_unfused(&x, &Tensor::zeros([3, 5], (Kind::Float, Device::Cpu)), &Tensor::zeros([3], (Kind::Float, Device::Cpu)), 1, Act::Relu).is_err(), "unfused: W's width");
}

/// The fused layer's own f32 tanh (the shim's `tanh_f32`) against tanh in double: within 4 ulp of
/// the correctly rounded value over a sweep of the float range (every 4099th bit pattern, both
/// signs), and exact on the special values. `X I^T + 0` is exact, so the layer's output is the
/// tanh of the input itself.
#[test]
fn the_f32_tanh_is_within_4_ulp() {
    let mut xs: Vec<f32> = (0..0x7f80_0000u32).step_by(4099).map(f32::from_bits).flat_map(|x| [x, -x]).collect();
    let special = [0.0f32, -0.0, f32::INFINITY, f32::NEG_INFINITY, f32::NAN, 9.0, 9.5, 9.6, 20.0, -1e-40, 1e-30];
    xs.extend(special);
    let n = xs.len() as i64;
    let x = Tensor::from_slice(&xs).view([n, 1]);
    let w = Tensor::ones([1, 1], (Kind::Float, Device::Cpu));
    let y = Vec::<f32>::try_from(linear_act(&x, &w, &Tensor::zeros([1], (Kind::Float, Device::Cpu)), 1, Act::Tanh).unwrap().view([n])).unwrap();
    let mut worst = (0.0f64, 0.0f32);
    for (&x, &t) in xs.iter().zip(&y) {
        let truth = (x as f64).tanh();
        if x.is_nan() {
            assert!(t.is_nan(), "tanh(NaN) = {t}");
            continue;
        }
        // (-0 + the zero bias is +0, so zeros are checked by value only.)
        assert!(x == 0.0 || t.is_sign_negative() == x.is_sign_negative(), "tanh({x:e}) = {t:e}: sign");
        let r = truth as f32;
        let ulp = (r.abs().next_up_or(f32::MAX) - r.abs()) as f64;
        let err = (truth - t as f64).abs() / ulp;
        if err > worst.0 {
            worst = (err, x);
        }
    }
    assert!(worst.0 <= 4.0, "tanh is {:.2} ulp off at {:e}", worst.0, worst.1);
    assert_eq!(&y[y.len() - special.len()..][..4], &[0.0, -0.0, 1.0, -1.0]);
}

/// The f32 tanh's bits with FMA: every 4,099th bit pattern from 1 and its negative, hashed. The
/// avx512f kernel (64-byte vectors) and the fma kernel (32-byte) must give these same bytes, and
/// the fused layer whichever of them the CPU picked: a change to the kernels' arithmetic shows
/// here, one to a width or a loop alone must not. (Until 2026-12-25 the avx512f kernel was a
/// 32-byte clone, which GCC contracted differently: 512 of these 1,043,716 values differed from
/// the fma kernel's in their last bits.) The baseline kernel (no FMA) rounds differently.
#[test]
fn the_f32_tanh_gives_the_same_bits_on_every_fma_kernel() {
    const PINNED: &str = "0ec7776f2a00605ea9f870033e15166e6dc88fef849c9b24246c7494c21052f2";
    // (From the first positive float: the fused layer adds its zero bias, which makes -0 +0.)
    let xs: Vec<f32> = (1..0x7f80_0000u32).step_by(4099).map(f32::from_bits).flat_map(|x| [x, -x]).collect();
    let hash = |y: &[f32]| blake3::hash(&y.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>()).to_hex().to_string();
    let mut ran = Vec::new();
    for isa in ["avx512f", "fma"] {
        let mut y = xs.clone();
        if flypipe_nn::roofline::tanh_f32_with(isa, &mut y) {
            assert_eq!(hash(&y), PINNED, "the {isa} kernel's tanh changed its bits");
            ran.push(isa);
        }
    }
    let mut y = xs.clone();
    assert!(flypipe_nn::roofline::tanh_f32_with("default", &mut y), "the baseline kernel runs everywhere");
    assert_ne!(hash(&y), PINNED, "the baseline kernel has no FMA: its bits should differ");
    assert!(!flypipe_nn::roofline::tanh_f32_with("sse9", &mut y.clone()), "an unknown level is refused");
    let picked = flypipe_nn::roofline::sparse_kernel_isa();
    if ran.contains(&picked) {
        let n = xs.len() as i64;
        let x = Tensor::from_slice(&xs).view([n, 1]);
        let w = Tensor::ones([1, 1], (Kind::Float, Device::Cpu));
        let y = Vec::<f32>::try_from(linear_act(&x, &w, &Tensor::zeros([1], (Kind::Float, Device::Cpu)), 1, Act::Tanh).unwrap().view([n])).unwrap();
        assert_eq!(hash(&y), PINNED, "the fused layer's tanh ({picked}) differs from its kernel's");
    }
    eprintln!("tanh kernels with the pinned bits here: {ran:?}; the fused layer uses {picked}");
}

trait NextUp {
    fn next_up_or(self, max: f32) -> f32;
}

impl NextUp for f32 {
    /// The next float above `self` (non-negative, finite), or `max`.
    fn next_up_or(self, max: f32) -> f32 {
        if self >= max { max } else { f32::from_bits(self.to_bits() + 1) }
    }
}

/// One layer's forward and its three gradients, as bytes (blake3 of each), on the kernel of
/// `isa` (`None`: the one picked at load time) at `threads` libtorch threads.
fn layer_hashes(isa: Option<&str>, threads: i32, rows: i64, i: i64, o: i64, group: i64, act: Act) -> Option<Vec<String>> {
    if !flypipe_nn::fused::force_kernel(isa) {
        return None;
    }
    let before = tch::get_num_threads();
    tch::set_num_threads(threads);
    // Inputs from the crate's own generator (libtorch's is shared with the tests running beside).
    let mut rng = flypipe_nn::rng::Rng::new(7);
    let x = rng.normal_tensor(&[rows, i]).set_requires_grad(true);
    let w = rng.normal_tensor(&[o, i]).set_requires_grad(true);
    let b = if group > 1 { rng.normal_tensor(&[rows / group, o]) } else { rng.normal_tensor(&[o]) }.set_requires_grad(true);
    let probe = rng.normal_tensor(&[rows, o]);
    let y = linear_act(&x, &w, &b, group as usize, act).unwrap();
    (&y * &probe).sum(Kind::Float).backward();
    let hash = |t: &Tensor| {
        let v = Vec::<f32>::try_from(t.contiguous().view([-1])).unwrap();
        blake3::hash(&v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>()).to_hex().to_string()
    };
    let out = vec![hash(&y), hash(&x.grad()), hash(&w.grad()), hash(&b.grad())];
    tch::set_num_threads(before);
    flypipe_nn::fused::force_kernel(None);
    Some(out)
}

/// Every output element is summed in one fixed order, so the avx512f and fma kernels give the
/// same bits (forward and every gradient), and so do 1 and 2 threads; the baseline kernel (no
/// FMA) agrees with them to rounding only. Shapes with and without panel tails (7 and 12
/// columns; f_psi's 32 x 32), row counts across tiles, blocks and per-neuron groups.
#[test]
fn the_fused_layer_gives_the_same_bits_on_every_fma_kernel_and_thread_count() {
    let mut ran = Vec::new();
    for (rows, i, o, group, act) in [(4100i64, 12i64, 7i64, 1i64, Act::Tanh), (16000, 32, 32, 8, Act::Relu), (2000, 32, 32, 1, Act::Tanh), (131, 40, 20, 1, Act::Identity)] {
        let what = format!("rows {rows}, {i} -> {o}, group {group}, {act:?}");
        let picked = layer_hashes(None, 1, rows, i, o, group, act).unwrap();
        assert_eq!(layer_hashes(None, 2, rows, i, o, group, act).unwrap(), picked, "{what}: 2 threads differ from 1");
        for isa in ["avx512f", "fma"] {
            if let Some(h) = layer_hashes(Some(isa), 1, rows, i, o, group, act) {
                assert_eq!(h, picked, "{what}: the {isa} kernel's bits differ from the picked kernel's");
                ran.push(isa);
            }
        }
        let base = layer_hashes(Some("default"), 1, rows, i, o, group, act).expect("the baseline kernel runs everywhere");
        if flypipe_nn::fused::kernel_isa() != "default" {
            assert_ne!(base, picked, "{what}: the baseline kernel has no FMA, its bits should differ");
        }
    }
    assert!(layer_hashes(Some("sse9"), 1, 8, 4, 4, 1, Act::Relu).is_none(), "an unknown level is refused");
    eprintln!("fused-layer kernels checked here: {ran:?}; picked {}", flypipe_nn::fused::kernel_isa());
}
