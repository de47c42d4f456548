//! The `device` parameter on every model. Everywhere: moving a model to the CPU changes nothing
//! (outputs, an IL run and its checkpoint bit for bit). Where libtorch sees a CUDA device (a GPU
//! machine with the CUDA build of torch, `FLYPIPE_TORCH=cuda`): each model on `cuda:0` gives
//! the CPU's outputs within float tolerance over recurrent steps with a partial reset, keeps its
//! state and outputs on the GPU, trains by IL to the CPU's losses within tolerance, and its
//! checkpoint reloads on the CPU. On a machine without one the GPU half says so and checks
//! that asking for `cuda` is an error naming the fix.

mod common;
use common::*;
use flypipe_nn::device::{self, DeviceSpec};
use flypipe_nn::flygm::Update;
use flypipe_nn::graph::Weights;
use flypipe_nn::il;
use flypipe_nn::models;
use flypipe_nn::policy::{self, Descriptors, Policy, PolicyConfig};
use flypipe_nn::checkpoint;
use tch::{Device, Kind, Tensor};

fn configs() -> Vec<(&'static str, PolicyConfig, Option<Weights>)> {
    vec![
        ("flygm", flygm_cfg(Descriptors::PerNeuron, Update::Replace, Weights::Weighted), Some(Weights::Weighted)),
        ("flygm_shared_gated", flygm_cfg(Descriptors::PerSuperClass, Update::Gated, Weights::Unweighted), Some(Weights::Unweighted)),
        ("mlp", mlp_cfg(), None),
        ("snn", snn_cfg(), None),
    ]
    .into_iter()
    .chain(gnn_layers().into_iter().map(|(name, l)| (name, gnn_cfg(l), Some(Weights::Unweighted))))
    .collect()
}

fn build(cfg: &PolicyConfig, w: Option<Weights>, device: Device) -> Box<dyn Policy> {
    let mut p = models::build(cfg, w.map(|w| graph(40, w)), 3).unwrap();
    p.to_device(device);
    p
}

/// Means and stds of 5 steps of 4 environments (CPU inputs), with environments 1 and 2 reset
/// after step 2; every output and state tensor must be on the model's device.
fn rollout(p: &mut dyn Policy) -> Vec<f32> {
    let _rng = policy::global_rng_lock();
    tch::manual_seed(11);
    let obs: Vec<Tensor> = (0..5).map(|_| Tensor::randn([4, OBS as i64], (Kind::Float, Device::Cpu)) * 2.0 + 3.0).collect();
    drop(_rng);
    p.reset();
    let mut v = Vec::new();
    for (t, o) in obs.iter().enumerate() {
        if t == 3 {
            p.reset_where(&[false, true, true, false]);
        }
        let g = tch::no_grad(|| p.step(o));
        assert_eq!((g.mean.device(), g.std.device()), (p.device(), p.device()), "outputs on the model's device");
        for s in p.state() {
            assert_eq!(s.device(), p.device(), "state on the model's device");
        }
        v.extend(Vec::<f32>::try_from(g.mean.flatten(0, -1)).unwrap());
        v.extend(Vec::<f32>::try_from(g.std.flatten(0, -1)).unwrap());
    }
    for s in p.initial_state(2) {
        assert_eq!(s.device(), p.device(), "initial state on the model's device");
    }
    v
}

fn short_il(p: &mut dyn Policy) -> il::Report {
    let data = teacher_dataset(6, 40, 5);
    il::train(p, &data, &il_params(2, 3e-3), 1, |_| {}).unwrap()
}

#[test]
fn moving_to_the_cpu_changes_nothing() {
    for (name, cfg, w) in configs() {
        let mut a = models::build(&cfg, w.map(|w| graph(40, w)), 3).unwrap();
        let mut b = build(&cfg, w, Device::Cpu);
        assert_eq!(b.device(), Device::Cpu, "{name}");
        assert_eq!(rollout(a.as_mut()), rollout(b.as_mut()), "{name}: outputs");
        let (ra, rb) = (short_il(a.as_mut()), short_il(b.as_mut()));
        let val = |r: &il::Report| r.epochs.iter().map(|e| e.val.loss).collect::<Vec<_>>();
        assert_eq!(val(&ra), val(&rb), "{name}: IL validation losses");
        let tensors = |p: &dyn Policy| checkpoint::named_tensors(p).into_iter().map(|(k, t)| (k, Vec::<f64>::try_from(t.to_kind(Kind::Double).flatten(0, -1)).unwrap())).collect::<Vec<_>>();
        assert_eq!(tensors(a.as_ref()), tensors(b.as_ref()), "{name}: trained weights");
    }
}

#[test]
fn models_on_cuda_match_the_cpu() {
    let Ok(gpu) = DeviceSpec::Cuda(0).resolve() else {
        let e = DeviceSpec::Cuda(0).resolve().unwrap_err().to_string();
        assert!(e.contains("FLYPIPE_TORCH=cuda"), "{e}");
        eprintln!("no CUDA device here: the GPU half of this test runs on a GPU machine (scripts/gpu-check)");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    for (name, cfg, w) in configs() {
        let mut cpu = build(&cfg, w, Device::Cpu);
        let mut cuda = build(&cfg, w, gpu);
        assert_eq!(cuda.device(), gpu, "{name}");
        let (a, b) = (rollout(cpu.as_mut()), rollout(cuda.as_mut()));
        let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs() / (1.0 + x.abs())).fold(0f32, f32::max);
        assert!(worst < 1e-4, "{name}: CPU and CUDA outputs differ by {worst} (relative)");
        let (ra, rb) = (short_il(cpu.as_mut()), short_il(cuda.as_mut()));
        for (ea, eb) in ra.epochs.iter().zip(&rb.epochs) {
            assert!((ea.val.loss - eb.val.loss).abs() < 1e-3 * (1.0 + ea.val.loss.abs()), "{name}: epoch {} val loss {} (CPU) vs {} (CUDA)", ea.epoch, ea.val.loss, eb.val.loss);
        }
        checkpoint::save(cuda.as_ref(), dir.path(), name).unwrap();
        let mut back = checkpoint::load(dir.path(), name, w.map(|w| graph(40, w))).unwrap();
        assert_eq!(back.device(), Device::Cpu);
        let (c, d) = (rollout(back.as_mut()), rollout(cuda.as_mut()));
        let worst = c.iter().zip(&d).map(|(x, y)| (x - y).abs() / (1.0 + x.abs())).fold(0f32, f32::max);
        assert!(worst < 1e-4, "{name}: the checkpoint saved from CUDA reloads on the CPU {worst} apart");
    }
    device::reset_peak_memory(gpu).unwrap();
    let _ = build(&configs()[0].1, Some(Weights::Weighted), gpu);
    assert!(device::peak_memory(gpu).unwrap().allocated > 0, "the peak counts the model's parameters");
}
