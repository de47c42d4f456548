//! Calling the C++ shim (`csrc/csr_matmul.cpp`, `csrc/linear_act.cpp`): turning what a call returned, a tensor or a
//! status with a malloc'd error message, into a `Result`. Shared by [`crate::sparse`],
//! [`crate::fused`] and [`crate::optim`].

use anyhow::{bail, Result};
use std::ffi::{c_char, CStr};
use tch::Tensor;
use torch_sys::C_tensor;

extern "C" {
    fn flypipe_free_error(err: *mut c_char);
}

/// The shim's error message (freed here), or "unknown error" for a null one.
///
/// # Safety
/// `err` must be null or a malloc'd C string from the shim, not used afterwards.
unsafe fn take_error(err: *mut c_char) -> String {
    if err.is_null() {
        return "unknown error".to_owned();
    }
    let m = CStr::from_ptr(err).to_string_lossy().into_owned();
    flypipe_free_error(err);
    m
}

/// Takes ownership of a tensor the shim returned, or turns its error message into an error.
///
/// # Safety
/// `out` and `err` must come from one shim call: `out` a fresh `torch::Tensor*` or null, and
/// then `err` null or a malloc'd C string.
pub(crate) unsafe fn from_shim(out: *mut C_tensor, err: *mut c_char, what: &str) -> Result<Tensor> {
    if out.is_null() {
        bail!("{what} failed: {}", take_error(err));
    }
    Ok(Tensor::from_ptr(out))
}

/// Turns a shim status (0 = success) and its error message into a result.
///
/// # Safety
/// `rc` and `err` must come from one shim call: `err` null or a malloc'd C string.
pub(crate) unsafe fn from_shim_status(rc: i32, err: *mut c_char, what: &str) -> Result<()> {
    if rc != 0 {
        bail!("{what} failed: {}", take_error(err));
    }
    Ok(())
}
