// The C++ side of flypipe-nn: libtorch custom autograd functions, which tch does not expose.
//
// 1. Y = W . H with a fixed sparse CSR matrix W and a dense H (CsrMatmul): backward computes
//    dL/dH = W^T . G with a precomputed CSR copy of W^T. (libtorch's own backward of
//    mm(csr, dense) multiplies with W.t(), a CSC view, which is many times slower on CPU.) No
//    gradient for W or W^T. On CPU both products run through spmm() below instead of
//    libtorch's CSR kernel (MKL): each output row is summed in CSR order into register
//    accumulators over a chunk of columns, so the output needs no zero fill, and every pass
//    gathers from one column chunk of H, which stays in cache on small graphs; on large ones
//    the rows a few entries ahead are prefetched. Measured at 1 thread (FlyGM graphs, H of
//    256 columns): 3.5x faster than at::mm(csr, dense) at 2,000 neurons, 1.5-2x at 139,255. A
//    row is never split between threads, so the result does not depend on the thread count.
//    Other devices use at::mm.
// 2. (The fused linear layer, LinearAct, is in linear_act.cpp; kernels.h has what both share.)
// 3. AdamW's update with caller-owned state (libtorch's own optimizer keeps its state out of
//    tch's reach, and a resumable run has to save it).
// 4. The accelerator's memory statistics (peak bytes of libtorch's caching allocator), which
//    tch does not expose; through ATen's device-generic accelerator API, so no CUDA header is
//    needed to compile this file. And loading libtorch_cuda.so at run time: torch-sys links it
//    without --no-as-needed, so a binary that references none of its symbols does not load it,
//    and libtorch then sees no CUDA device even where one exists.
//
// The sparse kernel is compiled for AVX-512, FMA (AVX2-class) and baseline x86-64, with a
// register width per level, picked at load time; the kernel clock (kernels.h) counts the time
// spent in the two custom functions (the roofline benchmark's attribution). Everything is
// called through a C ABI with the torch::Tensor pointers tch/torch-sys use (torch-sys:
// `typedef torch::Tensor *tensor`).
#include "kernels.h"

#include <torch/csrc/autograd/custom_function.h>
#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <ATen/DeviceAccelerator.h>

#include <dlfcn.h>

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace flypipe {
std::atomic<int64_t> kernel_ns[kKernels];
std::atomic<int64_t> kernel_calls[kKernels];
}  // namespace flypipe

namespace {

using namespace flypipe;

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// out[j0 .. j0 + NV * lanes(V)) = sum_k val[k] * h[col[k], same columns] over k in [k0, k1) of
// one row. The sum of each column is split into P interleaved partial sums over k (k mod P),
// added up at the end ((s0 + s1) + (s2 + s3)), so that with few accumulators the adds do not
// wait on each other; the order is fixed, so the result is too, and it depends on P only (not
// on V or NV).
template <typename V, typename T, int NV, int P, bool PREFETCH>
inline __attribute__((always_inline)) void row_block(const int32_t* col, const T* val, int64_t k0, int64_t k1,
                                                     int64_t nnz, const T* h, int64_t f, int64_t j0, T* out) {
  constexpr int64_t L = sizeof(V) / sizeof(T);
  constexpr int64_t PF = 16;
  V acc[P][NV];
  for (int p = 0; p < P; ++p)
    for (int i = 0; i < NV; ++i) acc[p][i] = V{};
  int64_t k = k0;
  for (; k + P <= k1; k += P) {
    // Rows of H are gathered at random: ask for the block of the row PF entries ahead (it may be
    // the next output row's) so that several cache misses are in flight at once.
    for (int p = 0; p < P; ++p) {
      if (PREFETCH && k + p + PF < nnz) {
        const T* ahead = h + static_cast<int64_t>(col[k + p + PF]) * f + j0;
        for (int i = 0; i < NV; ++i) __builtin_prefetch(ahead + i * L);
      }
    }
    for (int p = 0; p < P; ++p) {
      const T v = val[k + p];
      const T* hr = h + static_cast<int64_t>(col[k + p]) * f + j0;
      for (int i = 0; i < NV; ++i) acc[p][i] += v * load<V>(hr + i * L);
    }
  }
  for (int p = 0; k < k1; ++k, ++p) {
    const T v = val[k];
    const T* hr = h + static_cast<int64_t>(col[k]) * f + j0;
    for (int i = 0; i < NV; ++i) acc[p][i] += v * load<V>(hr + i * L);
  }
  if (P == 4) {
    for (int i = 0; i < NV; ++i) acc[0][i] = (acc[0][i] + acc[1][i]) + (acc[2][i] + acc[3][i]);
  } else if (P == 2) {
    for (int i = 0; i < NV; ++i) acc[0][i] = acc[0][i] + acc[1][i];
  }
  for (int i = 0; i < NV; ++i) store(out + j0 + i * L, acc[0][i]);
}

// Columns [j0, j0 + BYTES / sizeof(T)) of one row with P partial sums per column, as passes of
// at most 8 / P vectors of REG bytes (8 accumulators a pass: AVX-512 has 32 registers, AVX2 and
// SSE 16, and a 64-byte vector on AVX2 or SSE is two or four registers).
template <typename T, int BYTES, int REG, int P, bool PREFETCH>
inline __attribute__((always_inline)) void col_block(const int32_t* col, const T* val, int64_t k0, int64_t k1,
                                                     int64_t nnz, const T* h, int64_t f, int64_t j0, T* out) {
  constexpr int W = REG < BYTES ? REG : BYTES;  // vector bytes
  typedef typename Vec<T, W>::type V;
  constexpr int NVEC = BYTES / W;
  constexpr int NV = NVEC < 8 / P ? NVEC : 8 / P;
  constexpr int64_t LANES = W / sizeof(T);
  for (int v = 0; v < NVEC; v += NV) row_block<V, T, NV, P, PREFETCH>(col, val, k0, k1, nnz, h, f, j0 + v * LANES, out);
}

// Y[rows r0..r1) = W H for W in CSR (row pointers ptr, columns col, values val) and a dense,
// row-major H with f columns. Each row's columns go in blocks of 512, 128 and 64 bytes, then one
// of 32 and one of 16, then single values; the blocks sum with 1, 2, 4, 4 and 4 partial sums
// and the single values with 4. The vectors are REG bytes wide at most (64 with AVX-512, 32
// with AVX2, 16 with SSE), so the accumulators stay in registers; GCC spills 64-byte vectors
// without AVX-512, which cost 7x on AVX2 (measured at FlyGM's demo size). The result depends on
// the block structure only: the same for every REG. Rows are the outer loop: a row's entries
// gather from the same rows of H for each of its column blocks, which are then still in cache.
template <typename T, bool PREFETCH, int REG>
inline __attribute__((always_inline)) void spmm_rows(const int32_t* ptr, const int32_t* col, const T* val,
                                                     const T* h, int64_t f, T* y, int64_t r0, int64_t r1) {
  const int64_t nnz = ptr[r1];  // prefetch no further than this task's last entry
  constexpr int64_t L = 64 / sizeof(T);
  for (int64_t r = r0; r < r1; ++r) {
    const int64_t k0 = ptr[r], k1 = ptr[r + 1];
    T* out = y + r * f;
    int64_t j = 0;
    for (; j + 8 * L <= f; j += 8 * L) col_block<T, 512, REG, 1, PREFETCH>(col, val, k0, k1, nnz, h, f, j, out);
    for (; j + 2 * L <= f; j += 2 * L) col_block<T, 128, REG, 2, PREFETCH>(col, val, k0, k1, nnz, h, f, j, out);
    for (; j + L <= f; j += L) col_block<T, 64, REG, 4, false>(col, val, k0, k1, nnz, h, f, j, out);
    if (j + L / 2 <= f) {
      col_block<T, 32, REG, 4, false>(col, val, k0, k1, nnz, h, f, j, out);
      j += L / 2;
    }
    if (j + L / 4 <= f) {
      col_block<T, 16, REG, 4, false>(col, val, k0, k1, nnz, h, f, j, out);
      j += L / 4;
    }
    for (; j < f; ++j) {
      T acc[4] = {};
      int64_t k = k0;
      for (; k + 4 <= k1; k += 4)
        for (int p = 0; p < 4; ++p) acc[p] += val[k + p] * h[static_cast<int64_t>(col[k + p]) * f + j];
      for (int p = 0; k < k1; ++k, ++p) acc[p] += val[k] * h[static_cast<int64_t>(col[k]) * f + j];
      out[j] = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    }
  }
}

// One kernel per instruction-set level (AVX-512, FMA i.e. AVX2-class, baseline x86-64), each
// with its own register width, picked once at load time by the rule scripts/setup.sh records
// as `cpu_isa` (and env_facts::host_cpu_isa): avx512f if the CPU has it, else fma, else default.
#define FLYPIPE_SPMM_KERNELS(T, SUFFIX)                                                                        \
  template <int REG>                                                                                          \
  inline __attribute__((always_inline)) void spmm_##SUFFIX(const int32_t* ptr, const int32_t* col,            \
                                                           const T* val, const T* h, int64_t f, T* y,         \
                                                           int64_t r0, int64_t r1, bool prefetch) {           \
    if (prefetch) {                                                                                           \
      spmm_rows<T, true, REG>(ptr, col, val, h, f, y, r0, r1);                                                \
    } else {                                                                                                  \
      spmm_rows<T, false, REG>(ptr, col, val, h, f, y, r0, r1);                                               \
    }                                                                                                         \
  }                                                                                                           \
  __attribute__((target("avx512f"))) void spmm_##SUFFIX##_avx512f(const int32_t* p, const int32_t* c,        \
                                                                    const T* v, const T* h, int64_t f, T* y,  \
                                                                    int64_t r0, int64_t r1, bool pf) {        \
    spmm_##SUFFIX<64>(p, c, v, h, f, y, r0, r1, pf);                                                          \
  }                                                                                                           \
  __attribute__((target("fma"))) void spmm_##SUFFIX##_fma(const int32_t* p, const int32_t* c, const T* v,    \
                                                            const T* h, int64_t f, T* y, int64_t r0,          \
                                                            int64_t r1, bool pf) {                            \
    spmm_##SUFFIX<32>(p, c, v, h, f, y, r0, r1, pf);                                                          \
  }                                                                                                           \
  void spmm_##SUFFIX##_default(const int32_t* p, const int32_t* c, const T* v, const T* h, int64_t f, T* y,   \
                               int64_t r0, int64_t r1, bool pf) {                                             \
    spmm_##SUFFIX<16>(p, c, v, h, f, y, r0, r1, pf);                                                          \
  }                                                                                                           \
  typedef void (*spmm_##SUFFIX##_fn)(const int32_t*, const int32_t*, const T*, const T*, int64_t, T*, int64_t, \
                                     int64_t, bool);                                                          \
  spmm_##SUFFIX##_fn pick_spmm_##SUFFIX() {                                                                   \
    __builtin_cpu_init();                                                                                     \
    if (__builtin_cpu_supports("avx512f")) return spmm_##SUFFIX##_avx512f;                                    \
    if (__builtin_cpu_supports("fma")) return spmm_##SUFFIX##_fma;                                            \
    return spmm_##SUFFIX##_default;                                                                           \
  }                                                                                                           \
  const spmm_##SUFFIX##_fn spmm_rows_##SUFFIX = pick_spmm_##SUFFIX();
FLYPIPE_SPMM_KERNELS(float, f32)
FLYPIPE_SPMM_KERNELS(double, f64)

// W H for a CSR tensor W (int32 indices) and a dense H, on CPU.
at::Tensor spmm(const at::Tensor& w, const at::Tensor& h_in) {
  if (!w.device().is_cpu() || w.crow_indices().scalar_type() != at::kInt ||
      w.col_indices().scalar_type() != at::kInt || h_in.dim() != 2 ||
      (h_in.scalar_type() != at::kFloat && h_in.scalar_type() != at::kDouble) ||
      w.scalar_type() != h_in.scalar_type()) {
    return at::mm(w, h_in);
  }
  TORCH_CHECK(w.size(1) == h_in.size(0), "spmm: W is ", w.sizes(), ", H is ", h_in.sizes());
  const at::Tensor h = h_in.contiguous();
  const at::Tensor ptr = w.crow_indices().contiguous(), col = w.col_indices().contiguous();
  const at::Tensor val = w.values().contiguous();
  const int64_t n = w.size(0), f = h.size(1);
  at::Tensor y = at::empty({n, f}, h.options());
  if (n == 0 || f == 0) return y.zero_();
  const int32_t* p = ptr.data_ptr<int32_t>();
  const int32_t* c = col.data_ptr<int32_t>();
  // About 64 k multiply-adds per task.
  const int64_t grain = std::max<int64_t>(1, 65536 / std::max<int64_t>(1, f * (val.numel() / n + 1)));
  // Prefetching only pays when H does not fit in a core's cache (measured: it slows the
  // 2,000-neuron graph, where H is at most 2 MB, and speeds up the 139,255-neuron one).
  const bool prefetch = h.numel() * h.element_size() > (int64_t{8} << 20);
  if (h.scalar_type() == at::kFloat) {
    const float* v = val.data_ptr<float>();
    const float* hp = h.data_ptr<float>();
    float* yp = y.data_ptr<float>();
    at::parallel_for(0, n, grain, [&](int64_t r0, int64_t r1) { spmm_rows_f32(p, c, v, hp, f, yp, r0, r1, prefetch); });
  } else {
    const double* v = val.data_ptr<double>();
    const double* hp = h.data_ptr<double>();
    double* yp = y.data_ptr<double>();
    at::parallel_for(0, n, grain, [&](int64_t r0, int64_t r1) { spmm_rows_f64(p, c, v, hp, f, yp, r0, r1, prefetch); });
  }
  return y;
}

struct CsrMatmul : public torch::autograd::Function<CsrMatmul> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& h, const at::Tensor& w,
                            const at::Tensor& wt) {
    ctx->saved_data["wt"] = wt;
    KernelTimer timer(kSpmmFwd);
    return spmm(w, h);
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    at::Tensor wt = ctx->saved_data["wt"].toTensor();
    at::Tensor g = grads[0];
    at::Tensor gh;
    if (g.defined()) {
      KernelTimer timer(kSpmmBwd);
      gh = spmm(wt, g);
    }
    return {gh, at::Tensor(), at::Tensor()};
  }
};

}  // namespace

extern "C" {

// Returns a new tensor (owned by the caller) or nullptr with *err set to a malloc'd message.
at::Tensor* flypipe_csr_matmul(const at::Tensor* h, const at::Tensor* w, const at::Tensor* wt,
                               char** err) {
  return guarded<at::Tensor*>(err, nullptr, [&] { return new at::Tensor(CsrMatmul::apply(*h, *w, *wt)); });
}

// One AdamW update of params[0..n) with their moment estimates and per-parameter step counts,
// with exactly the operations of libtorch's torch::optim::AdamW::step (amsgrad off): a
// parameter without a gradient is skipped and keeps its count. Returns 0, or -1 with *err set.
int flypipe_adamw_step(at::Tensor* const* params, at::Tensor* const* exp_avg, at::Tensor* const* exp_avg_sq,
                       int64_t* steps, int64_t n, double lr, double beta1, double beta2, double eps,
                       const double* weight_decay, char** err) {
  return guarded(err, -1, [&] {
    at::NoGradGuard no_grad;
    for (int64_t i = 0; i < n; ++i) {
      at::Tensor& p = *params[i];
      const at::Tensor& grad = p.grad();
      if (!grad.defined()) continue;
      if (weight_decay[i] != 0) p.mul_(1 - lr * weight_decay[i]);
      steps[i] += 1;
      const double bias_correction1 = 1 - std::pow(beta1, static_cast<double>(steps[i]));
      const double bias_correction2 = 1 - std::pow(beta2, static_cast<double>(steps[i]));
      exp_avg[i]->mul_(beta1).add_(grad, 1 - beta1);
      exp_avg_sq[i]->mul_(beta2).addcmul_(grad, grad, 1 - beta2);
      at::Tensor denom = (exp_avg_sq[i]->sqrt() / std::sqrt(bias_correction2)).add_(eps);
      const double step_size = lr / bias_correction1;
      p.addcdiv_(*exp_avg[i], denom, -step_size);
    }
    return 0;
  });
}

// Drops the gradients of params[0..n) (libtorch's Optimizer::zero_grad with set_to_none).
void flypipe_zero_grad(at::Tensor* const* params, int64_t n) {
  for (int64_t i = 0; i < n; ++i) {
    at::Tensor& g = params[i]->mutable_grad();
    if (g.defined()) {
      g.detach_();
      g.reset();
    }
  }
}

// Peak bytes allocated and reserved on accelerator device `index` since the last reset
// (torch.cuda.max_memory_allocated / max_memory_reserved). Returns 0, or -1 with *err set (no
// accelerator in this libtorch, or no such device).
int flypipe_device_memory(int64_t index, int64_t* peak_allocated, int64_t* peak_reserved, char** err) {
  return guarded(err, -1, [&] {
    const auto stats = at::accelerator::getDeviceStats(static_cast<c10::DeviceIndex>(index));
    const auto all = static_cast<size_t>(c10::CachingAllocator::StatType::AGGREGATE);
    *peak_allocated = stats.allocated_bytes[all].peak;
    *peak_reserved = stats.reserved_bytes[all].peak;
    return 0;
  });
}

// Loads libtorch_cuda.so (found through the executable's run path, which points into the venv's
// torch/lib), whose static initialisers register libtorch's CUDA backend. Returns 0, or -1 with
// *err set to dlerror()'s message (the CPU-minimal torch install lacks the CUDA libraries it
// needs).
int flypipe_load_cuda(char** err) {
  *err = nullptr;
  if (dlopen("libtorch_cuda.so", RTLD_NOW | RTLD_GLOBAL) != nullptr) return 0;
  const char* msg = dlerror();
  *err = dup_message(msg != nullptr ? msg : "dlopen(libtorch_cuda.so) failed");
  return -1;
}

// Starts a new peak for flypipe_device_memory. Returns 0, or -1 with *err set.
int flypipe_device_reset_peak(int64_t index, char** err) {
  return guarded(err, -1, [&] {
    at::accelerator::resetPeakStats(static_cast<c10::DeviceIndex>(index));
    return 0;
  });
}

void flypipe_free_error(char* err) { std::free(err); }

// Copies the kernel clock (nanoseconds and calls of the sparse forward, sparse backward, fused
// linear forward and backward; 4 each) into ns and calls, and starts it again from zero.
void flypipe_kernel_clock(int64_t* ns, int64_t* calls) {
  for (int k = 0; k < kKernels; ++k) {
    ns[k] = kernel_ns[k].exchange(0);
    calls[k] = kernel_calls[k].exchange(0);
  }
}

// The instruction-set level of the sparse kernel picked at load time (avx512f, fma, default).
const char* flypipe_spmm_isa() {
  if (spmm_rows_f32 == spmm_f32_avx512f) return "avx512f";
  if (spmm_rows_f32 == spmm_f32_fma) return "fma";
  return "default";
}

}  // extern "C"
