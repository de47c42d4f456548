//! Where the models compute: the `device` parameter of the `il`, `ppo` and `eval` stages
//! (`cpu`, `cuda` = `cuda:0`, or `cuda:N`), and what a run on an accelerator needs besides.
//!
//! Every model is built on the CPU, its parameters drawn from the CPU generator, and then moved
//! ([`crate::policy::Policy::to_device`]), so a seed gives the same initial weights on every
//! device. Observations enter and actions leave on the CPU: a model moves its input to its
//! device in [`crate::policy::PolicyCore::observe`], and the training loops move their targets
//! and read their outputs back at the loop's edge. Physics stays on CPU threads.
//!
//! On the CPU the same run twice gives the same bits. On CUDA it does not in general: cuSPARSE's
//! CSR product and atomics-based reductions (the GNNs' scatters) may sum in a different order
//! from run to run. The device is part of the stage's parameters, hence of its cache key, so
//! CPU and GPU results never share an entry.

use anyhow::{bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use std::ffi::c_char;
use std::fmt;
use std::str::FromStr;

extern "C" {
    fn flypipe_device_memory(index: i64, peak_allocated: *mut i64, peak_reserved: *mut i64, err: *mut *mut c_char) -> i32;
    fn flypipe_device_reset_peak(index: i64, err: *mut *mut c_char) -> i32;
    fn flypipe_load_cuda(err: *mut *mut c_char) -> i32;
}

/// A `device` parameter as written in `pipeline.yaml`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum DeviceSpec {
    /// The CPU (libtorch's CPU kernels and the project's own CSR and fused-linear kernels).
    #[default]
    Cpu,
    /// CUDA device `N` (`cuda` is `cuda:0`).
    Cuda(usize),
}

impl FromStr for DeviceSpec {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "cpu" => Ok(DeviceSpec::Cpu),
            "cuda" => Ok(DeviceSpec::Cuda(0)),
            _ => match s.strip_prefix("cuda:") {
                Some(n) => Ok(DeviceSpec::Cuda(n.parse().with_context(|| format!("device {s:?}: {n:?} is not a device number"))?)),
                None => bail!("device {s:?}: expected cpu, cuda or cuda:N"),
            },
        }
    }
}

impl fmt::Display for DeviceSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DeviceSpec::Cpu => write!(f, "cpu"),
            DeviceSpec::Cuda(n) => write!(f, "cuda:{n}"),
        }
    }
}

impl Serialize for DeviceSpec {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for DeviceSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        String::deserialize(d)?.parse().map_err(|e: anyhow::Error| serde::de::Error::custom(format!("{e:#}")))
    }
}

impl DeviceSpec {
    /// The libtorch device, checked to exist here: a CUDA device needs the CUDA build of torch
    /// (`FLYPIPE_TORCH=cuda ./flypipe setup`; torch 2.13 is built for CUDA 13, which needs an
    /// NVIDIA driver >= 580) and a visible GPU with that number.
    pub fn resolve(self) -> Result<tch::Device> {
        match self {
            DeviceSpec::Cpu => Ok(tch::Device::Cpu),
            DeviceSpec::Cuda(n) => {
                // Load first: libtorch caches its CUDA hooks at the first query, so asking
                // is_available before the backend is loaded would fix the answer at "no".
                let loaded = load_cuda_backend();
                ensure!(
                    tch::Cuda::is_available(),
                    "device {self}: libtorch sees no CUDA device here (no NVIDIA GPU or driver, a driver older than 580 for CUDA 13, \
                     or the CPU build of torch: FLYPIPE_TORCH=cuda ./flypipe setup installs the CUDA build){}",
                    loaded.err().map(|e| format!("; loading libtorch_cuda.so: {e:#}")).unwrap_or_default()
                );
                let count = tch::Cuda::device_count();
                ensure!((n as i64) < count, "device {self}: libtorch sees {count} CUDA device(s), numbered from 0");
                Ok(tch::Device::Cuda(n))
            }
        }
    }
}

/// What a model stage sets up first: libtorch's intra-op threads (`torch_threads`, at least 1)
/// and the device its `device` parameter names, resolved (`stage` names the parameter in the
/// error, e.g. `il.params.device`).
pub fn init_torch(stage: &str, torch_threads: usize, device: DeviceSpec) -> Result<tch::Device> {
    tch::set_num_threads(torch_threads.max(1) as i32);
    device.resolve().with_context(|| format!("{stage}.params.device"))
}

/// Loads libtorch's CUDA backend (`libtorch_cuda.so`) into the process if it is not there:
/// torch-sys links it "as needed", and nothing in a binary refers to it by symbol, so without
/// this libtorch reports no CUDA device even on a GPU machine. Harmless when already loaded.
pub fn load_cuda_backend() -> Result<()> {
    let mut err: *mut c_char = std::ptr::null_mut();
    // SAFETY: an error slot for the duration of the call.
    let rc = unsafe { flypipe_load_cuda(&mut err) };
    // SAFETY: rc and err come from that call.
    unsafe { crate::shim::from_shim_status(rc, err, "dlopen") }
}

/// Waits until every kernel queued on `device` has finished (nothing to wait for on the CPU),
/// so that a wall-clock time covers the work and not only its launch.
pub fn synchronize(device: tch::Device) {
    if let tch::Device::Cuda(n) = device {
        tch::Cuda::synchronize(n as i64);
    }
}

/// Peak memory of libtorch's caching allocator on an accelerator since the last
/// [`reset_peak_memory`]: bytes handed to tensors and bytes reserved from the device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct PeakMemory {
    /// Peak bytes allocated to tensors (`torch.cuda.max_memory_allocated`).
    pub allocated: u64,
    /// Peak bytes reserved by the caching allocator (`torch.cuda.max_memory_reserved`).
    pub reserved: u64,
}

/// The peak memory on CUDA device `device` (an error on the CPU, or where libtorch has no
/// accelerator).
pub fn peak_memory(device: tch::Device) -> Result<PeakMemory> {
    let tch::Device::Cuda(n) = device else { bail!("peak_memory: {device:?} is not an accelerator") };
    let (mut a, mut r) = (0i64, 0i64);
    let mut err: *mut c_char = std::ptr::null_mut();
    // SAFETY: two live i64 outputs and an error slot for the duration of the call.
    let rc = unsafe { flypipe_device_memory(n as i64, &mut a, &mut r, &mut err) };
    // SAFETY: rc and err come from that call.
    unsafe { crate::shim::from_shim_status(rc, err, "reading the accelerator's memory statistics")? };
    Ok(PeakMemory { allocated: a as u64, reserved: r as u64 })
}

/// Starts a new peak for [`peak_memory`] on CUDA device `device`.
pub fn reset_peak_memory(device: tch::Device) -> Result<()> {
    let tch::Device::Cuda(n) = device else { bail!("reset_peak_memory: {device:?} is not an accelerator") };
    let mut err: *mut c_char = std::ptr::null_mut();
    // SAFETY: an error slot for the duration of the call.
    let rc = unsafe { flypipe_device_reset_peak(n as i64, &mut err) };
    // SAFETY: rc and err come from that call.
    unsafe { crate::shim::from_shim_status(rc, err, "resetting the accelerator's peak memory") }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_parameters_parse_and_print() {
        assert_eq!("cpu".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cpu);
        assert_eq!("cuda".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cuda(0));
        assert_eq!("cuda:3".parse::<DeviceSpec>().unwrap(), DeviceSpec::Cuda(3));
        assert_eq!(DeviceSpec::Cuda(3).to_string(), "cuda:3");
        for bad in ["gpu", "cuda:", "cuda:x", "CPU", "cuda:-1"] {
            let e = bad.parse::<DeviceSpec>().unwrap_err().to_string();
            assert!(e.contains(&format!("{bad:?}")), "{bad}: {e}");
        }
        let v: DeviceSpec = serde_json::from_str("\"cuda:1\"").unwrap();
        assert_eq!(v, DeviceSpec::Cuda(1));
        assert_eq!(serde_json::to_string(&v).unwrap(), "\"cuda:1\"");
        assert!(serde_json::from_str::<DeviceSpec>("\"tpu\"").unwrap_err().to_string().contains("cpu, cuda or cuda:N"));
    }

    #[test]
    fn a_missing_gpu_is_a_clear_error() {
        assert_eq!(DeviceSpec::Cpu.resolve().unwrap(), tch::Device::Cpu);
        if tch::Cuda::is_available() {
            let n = tch::Cuda::device_count() as usize;
            assert!(DeviceSpec::Cuda(n).resolve().unwrap_err().to_string().contains("numbered from 0"));
        } else {
            let e = DeviceSpec::Cuda(0).resolve().unwrap_err().to_string();
            assert!(e.contains("cuda:0") && e.contains("FLYPIPE_TORCH=cuda"), "{e}");
            assert!(peak_memory(tch::Device::Cpu).is_err());
        }
    }
}
