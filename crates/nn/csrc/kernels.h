// What the shim's two source files share: GCC vector types with unaligned loads and stores, the
// kernel clock (the roofline benchmark's attribution of an update's time), and the error
// convention of the C ABI entry points (no exception crosses into Rust).
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <exception>

namespace flypipe {

// 64-, 32- and 16-byte vectors of T; GCC lowers each to whatever registers the function's
// target has (one zmm, two ymm, four xmm, ...). Loads and stores go through memcpy (unaligned
// moves): an alignment attribute would be dropped on a template argument.
template <typename T, int BYTES> struct Vec { typedef T type __attribute__((vector_size(BYTES))); };
template <typename V, typename T> inline __attribute__((always_inline)) V load(const T* p) {
  V v;
  __builtin_memcpy(&v, p, sizeof(V));
  return v;
}
template <typename V, typename T> inline __attribute__((always_inline)) void store(T* p, const V& v) {
  __builtin_memcpy(p, &v, sizeof(V));
}

// Wall time and calls per kernel (sparse forward, sparse backward, fused linear forward,
// backward) since the last read (flypipe_kernel_clock). Two clock reads per call (tens of
// nanoseconds against calls of tens of microseconds or more).
enum Kernel : int { kSpmmFwd = 0, kSpmmBwd = 1, kLinearFwd = 2, kLinearBwd = 3, kKernels = 4 };
extern std::atomic<int64_t> kernel_ns[kKernels];
extern std::atomic<int64_t> kernel_calls[kKernels];
struct KernelTimer {
  Kernel k;
  std::chrono::steady_clock::time_point t0 = std::chrono::steady_clock::now();
  explicit KernelTimer(Kernel k) : k(k) {}
  ~KernelTimer() {
    const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t0).count();
    kernel_ns[k].fetch_add(ns, std::memory_order_relaxed);
    kernel_calls[k].fetch_add(1, std::memory_order_relaxed);
  }
};

// A malloc'd copy of msg (freed by flypipe_free_error).
inline char* dup_message(const char* msg) {
  size_t n = std::strlen(msg);
  char* out = static_cast<char*>(std::malloc(n + 1));
  if (out != nullptr) std::memcpy(out, msg, n + 1);
  return out;
}

// Runs f() for an extern "C" entry point: its result, or `failed` with *err set to a malloc'd
// message when it throws.
template <class R, class F>
R guarded(char** err, R failed, F f) {
  *err = nullptr;
  try {
    return f();
  } catch (const std::exception& e) {
    *err = dup_message(e.what());
  } catch (...) {
    *err = dup_message("unknown C++ exception");
  }
  return failed;
}

}  // namespace flypipe
