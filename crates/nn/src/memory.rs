//! Keep freed memory for reuse instead of returning it to the kernel.
//!
//! A training step allocates and frees the same large tensors over and over (FlyGM at v783
//! size: `[N, B*C]` = 143 MB per state at B = 8). glibc serves every block above 32 MiB (its
//! largest mmap threshold) with a fresh `mmap`, so each of those tensors costs a page fault
//! per 4 KiB page on first touch, every time: measured, `tanh` of a 143 MB tensor took 99 ms
//! with fresh pages and 28 ms with reused ones. [`keep_freed_memory`] turns mmap off for
//! `malloc` (large blocks come from the heap too) and never trims the heap, so freed blocks
//! are reused as they are. The price: memory freed by the process is not given back to the
//! system until it exits (a stage process is short-lived), and freed blocks of different sizes
//! fragment the heap. Measured (`flygm_step` bench, 1 thread): FlyGM at v783 size, B = 8, one
//! training step 4.08 s -> 2.75 s, peak RSS 2.5 GB -> 3.4 GB; at demo size (2,000 neurons) the
//! peak is unchanged (381 vs 387 MiB at B = 8) and a step at B = 1 is 5.2 -> 4.0 ms.

/// Makes glibc's `malloc` serve large blocks from the heap and keep freed memory (see the
/// module doc). Process-wide; call it once at the start of `main`. Returns whether both
/// settings were accepted (always `false` off glibc, where it does nothing).
pub fn keep_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn mallopt(param: std::ffi::c_int, value: std::ffi::c_int) -> std::ffi::c_int;
        }
        const M_TRIM_THRESHOLD: std::ffi::c_int = -1;
        const M_MMAP_MAX: std::ffi::c_int = -4;
        // SAFETY: mallopt only changes allocator parameters; both are documented glibc options.
        unsafe { mallopt(M_MMAP_MAX, 0) == 1 && mallopt(M_TRIM_THRESHOLD, std::ffi::c_int::MAX) == 1 }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}
