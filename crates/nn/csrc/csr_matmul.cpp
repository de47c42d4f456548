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
// 2. Y = act(X W^T + bias) (LinearAct): a linear layer fused with its bias (optionally one
//    row per group of rows) and activation, blockwise, forward and backward; tanh in f32 is
//    our own vectorised one (tanh_f32, within 3.2 ulp).
// 3. AdamW's update with caller-owned state (libtorch's own optimizer keeps its state out of
//    tch's reach, and a resumable run has to save it).
// 4. The accelerator's memory statistics (peak bytes of libtorch's caching allocator), which
//    tch does not expose; through ATen's device-generic accelerator API, so no CUDA header is
//    needed to compile this file. And loading libtorch_cuda.so at run time: torch-sys links it
//    without --no-as-needed, so a binary that references none of its symbols does not load it,
//    and libtorch then sees no CUDA device even where one exists.
//
// The kernels are compiled for AVX-512, FMA (AVX2-class) and baseline x86-64, picked at load
// time (the sparse kernel with a register width per level, the others as GCC target clones); a
// kernel clock counts the time spent in the two custom functions (the roofline benchmark's
// attribution). Everything is called through a C ABI with the torch::Tensor pointers
// tch/torch-sys use (torch-sys: `typedef torch::Tensor *tensor`).
#include <torch/csrc/autograd/custom_function.h>
#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <ATen/DeviceAccelerator.h>

#include <dlfcn.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <exception>

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// 64-, 32- and 16-byte vectors of T; GCC lowers each to whatever registers the clone has (one
// zmm, two ymm, four xmm, ...). Loads and stores go through memcpy (unaligned moves): an
// alignment attribute would be dropped on a template argument.
template <typename T, int BYTES> struct Vec { typedef T type __attribute__((vector_size(BYTES))); };
template <typename V, typename T> inline __attribute__((always_inline)) V load(const T* p) {
  V v;
  __builtin_memcpy(&v, p, sizeof(V));
  return v;
}
template <typename V, typename T> inline __attribute__((always_inline)) void store(T* p, const V& v) {
  __builtin_memcpy(p, &v, sizeof(V));
}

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

// The row kernels of LinearAct below: one clone per instruction-set level, chosen at load time.
#define FLYPIPE_CLONES __attribute__((target_clones("avx512f", "fma", "default")))

// Wall time and calls per kernel (sparse forward, sparse backward, fused linear forward,
// backward) since the last read: the roofline benchmark's attribution of an update's time.
// Two clock reads per call (tens of nanoseconds against calls of a millisecond or more).
enum Kernel : int { kSpmmFwd = 0, kSpmmBwd = 1, kLinearFwd = 2, kLinearBwd = 3, kKernels = 4 };
std::atomic<int64_t> kernel_ns[kKernels];
std::atomic<int64_t> kernel_calls[kKernels];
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

// Y = act(X W^T + bias) for X [R, I] and W [O, I]; bias is [O] (every row) or [G, O] with
// row r using bias[r / group] (FlyGM's per-neuron descriptor term: rows are neuron-major,
// `group` = environments). act: 0 identity, 1 ReLU, 2 tanh.
//
// Rows go in blocks of kBlock: per block one GEMM into Y's rows, then bias and activation over
// the block while it is in cache. The backward does the same per block: dPre = dY * act'(Y),
// dX = dPre W, dW += dPre^T X, dbias += row sums of dPre (per group), so neither the
// pre-activation nor dPre is ever materialised at full size. Sums over blocks run in block
// order: deterministic for a given libtorch thread count.
constexpr int64_t kBlock = 2048;
enum Act : int64_t { kIdentity = 0, kRelu = 1, kTanh = 2 };

template <typename T>
inline __attribute__((always_inline)) void add_bias_act_rows(T* __restrict y, const T* __restrict bias, int64_t r0,
                                                             int64_t rows, int64_t o, int64_t group, bool bias_rows,
                                                             int64_t act) {
  for (int64_t i = 0; i < rows; ++i) {
    T* __restrict yr = y + i * o;
    const T* __restrict br = bias_rows ? bias + ((r0 + i) / group) * o : bias;
    if (act == kRelu) {
      for (int64_t j = 0; j < o; ++j) {
        const T v = yr[j] + br[j];
        yr[j] = v > T(0) ? v : T(0);
      }
    } else {
      for (int64_t j = 0; j < o; ++j) yr[j] += br[j];
    }
  }
}

// dPre = dY * act'(Y) for one block (into dpre), and the block's bias-gradient sums.
template <typename T>
inline __attribute__((always_inline)) void act_grad_rows(const T* __restrict gy, const T* __restrict y,
                                                         T* __restrict dpre, T* __restrict gb, int64_t r0,
                                                         int64_t rows, int64_t o, int64_t group, bool bias_rows,
                                                         int64_t act) {
  for (int64_t i = 0; i < rows; ++i) {
    const T* __restrict g = gy + i * o;
    const T* __restrict yr = y + i * o;
    T* __restrict d = dpre + i * o;
    if (act == kRelu) {
      for (int64_t j = 0; j < o; ++j) d[j] = yr[j] > T(0) ? g[j] : T(0);
    } else if (act == kTanh) {
      for (int64_t j = 0; j < o; ++j) d[j] = g[j] * (T(1) - yr[j] * yr[j]);
    } else {
      for (int64_t j = 0; j < o; ++j) d[j] = g[j];
    }
    T* __restrict b = bias_rows ? gb + ((r0 + i) / group) * o : gb;
    for (int64_t j = 0; j < o; ++j) b[j] += d[j];
  }
}

// tanh of n floats in place, vectorised: tanh|x| = e / (e + 2) with e = expm1(2|x|), the sign
// put back, |x| > 9.5 taken as 9.5 (tanh rounds to 1 there). expm1(y): y = k ln2 + r with
// |r| <= ln2 / 2 (ln2 in two parts, so that k ln2 is exact), expm1(r) by its Taylor series to
// r^7, then 2^k (expm1(r) + 1) - 1 = 2^k expm1(r) + (2^k - 1). NaN stays NaN, +-0 and the
// infinities map as tanh does. Measured against tanh in double over every 37th positive float
// and its negative: at most 3.2 ulp off (libtorch's own tanh, Sleef's 1-ulp version, is 5x
// slower at f_psi's shape on AVX2). With FMA (the avx512f and fma clones) the products and sums
// contract to fused multiply-adds, so the default clone's results differ in the last bits, as
// for every other kernel here.
template <int BYTES>
inline __attribute__((always_inline)) typename Vec<float, BYTES>::type tanh_vec(typename Vec<float, BYTES>::type x) {
  typedef typename Vec<float, BYTES>::type V;
  typedef typename Vec<int32_t, BYTES>::type VI;
  typedef typename Vec<uint32_t, BYTES>::type VU;
  const VU sign = __builtin_bit_cast(VU, x) & 0x80000000u;
  const V ax = __builtin_bit_cast(V, __builtin_bit_cast(VU, x) & 0x7fffffffu);
  const V y = 2.0f * (ax > 9.5f ? V{} + 9.5f : ax);  // NaN stays NaN
  const V yc = y >= 0.0f ? y : V{};                   // NaN -> 0 for the exponent only
  const VI k = __builtin_convertvector(yc * 1.44269504088896341f + 0.5f, VI);
  const V kf = __builtin_convertvector(k, V);
  const V r = (y - kf * 0.693359375f) + kf * 2.12194440e-4f;
  const V p = r * (1.0f + r * (0.5f + r * (1.0f / 6 + r * (1.0f / 24 + r * (1.0f / 120 + r * (1.0f / 720 + r * (1.0f / 5040)))))));
  const V s = __builtin_bit_cast(V, (__builtin_bit_cast(VU, k) + 127u) << 23);
  const V e = s * p + (s - 1.0f);
  const V t = e / (e + 2.0f);
  return __builtin_bit_cast(V, __builtin_bit_cast(VU, t) | sign);
}

// tanh_vec over n floats, BYTES at a time (the tail through one zero-padded vector). Each lane's
// arithmetic is the same at every width, so the width changes the speed only, not the bits.
template <int BYTES>
inline __attribute__((always_inline)) void tanh_rows(float* y, int64_t n) {
  typedef typename Vec<float, BYTES>::type V;
  constexpr int64_t L = BYTES / sizeof(float);
  int64_t i = 0;
  for (; i + L <= n; i += L) store(y + i, tanh_vec<BYTES>(load<V>(y + i)));
  if (i < n) {
    V v{};
    __builtin_memcpy(&v, y + i, (n - i) * sizeof(float));
    v = tanh_vec<BYTES>(v);
    __builtin_memcpy(y + i, &v, (n - i) * sizeof(float));
  }
}

// One tanh per instruction-set level, each at its register width (the avx512f one was 32-byte
// vectors like the fma one until 2026-12-25: half its width), picked at load time by the
// sparse kernel's rule.
__attribute__((target("avx512f"))) void tanh_f32_avx512f(float* y, int64_t n) { tanh_rows<64>(y, n); }
__attribute__((target("fma"))) void tanh_f32_fma(float* y, int64_t n) { tanh_rows<32>(y, n); }
void tanh_f32_default(float* y, int64_t n) { tanh_rows<16>(y, n); }
typedef void (*tanh_f32_fn)(float*, int64_t);
tanh_f32_fn pick_tanh_f32() {
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f")) return tanh_f32_avx512f;
  if (__builtin_cpu_supports("fma")) return tanh_f32_fma;
  return tanh_f32_default;
}
const tanh_f32_fn tanh_f32 = pick_tanh_f32();

#define FLYPIPE_ROW_KERNELS(T, SUFFIX)                                                                        \
  FLYPIPE_CLONES void add_bias_act_##SUFFIX(T* y, const T* bias, int64_t r0, int64_t rows, int64_t o,         \
                                            int64_t group, bool bias_rows, int64_t act) {                     \
    add_bias_act_rows<T>(y, bias, r0, rows, o, group, bias_rows, act);                                        \
  }                                                                                                           \
  FLYPIPE_CLONES void act_grad_##SUFFIX(const T* gy, const T* y, T* dpre, T* gb, int64_t r0, int64_t rows,    \
                                        int64_t o, int64_t group, bool bias_rows, int64_t act) {              \
    act_grad_rows<T>(gy, y, dpre, gb, r0, rows, o, group, bias_rows, act);                                    \
  }                                                                                                           \
  inline void add_bias_act(T* y, const T* bias, int64_t r0, int64_t rows, int64_t o, int64_t group,           \
                           bool bias_rows, int64_t act) {                                                     \
    add_bias_act_##SUFFIX(y, bias, r0, rows, o, group, bias_rows, act);                                       \
  }                                                                                                           \
  inline void act_grad(const T* gy, const T* y, T* dpre, T* gb, int64_t r0, int64_t rows, int64_t o,          \
                       int64_t group, bool bias_rows, int64_t act) {                                          \
    act_grad_##SUFFIX(gy, y, dpre, gb, r0, rows, o, group, bias_rows, act);                                   \
  }
FLYPIPE_ROW_KERNELS(float, f32)
FLYPIPE_ROW_KERNELS(double, f64)

struct LinearAct : public torch::autograd::Function<LinearAct> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& x_in, const at::Tensor& w,
                            const at::Tensor& bias_in, int64_t group, int64_t act) {
    TORCH_CHECK(x_in.dim() == 2 && w.dim() == 2 && x_in.size(1) == w.size(1), "linear_act: X is ", x_in.sizes(),
                ", W is ", w.sizes());
    TORCH_CHECK(act == kIdentity || act == kRelu || act == kTanh, "linear_act: unknown activation ", act);
    KernelTimer timer(kLinearFwd);
    const at::Tensor x = x_in.contiguous();
    const at::Tensor bias = bias_in.contiguous();
    const int64_t r = x.size(0), o = w.size(0);
    const bool bias_rows = bias.dim() == 2;
    TORCH_CHECK(bias_rows ? (group > 0 && bias.size(0) * group == r && bias.size(1) == o)
                          : (bias.dim() == 1 && bias.size(0) == o),
                "linear_act: bias ", bias.sizes(), " does not fit ", r, " rows of ", o, " (group ", group, ")");
    at::Tensor y = at::empty({r, o}, x.options());
    const at::Tensor wt = w.t();
    for (int64_t r0 = 0; r0 < r; r0 += kBlock) {
      const int64_t n = std::min(kBlock, r - r0);
      at::Tensor yb = y.narrow(0, r0, n);
      at::mm_out(yb, x.narrow(0, r0, n), wt);
      AT_DISPATCH_FLOATING_TYPES(y.scalar_type(), "linear_act", [&] {
        add_bias_act(yb.data_ptr<scalar_t>(), bias.data_ptr<scalar_t>(), r0, n, o, group, bias_rows,
                                    act);
      });
      if (act == kTanh) {
        if (y.scalar_type() == at::kFloat) {
          tanh_f32(yb.data_ptr<float>(), n * o);
        } else {
          yb.tanh_();  // double (the gradient checks): libtorch's
        }
      }
    }
    ctx->save_for_backward({x, w, y});
    ctx->saved_data["group"] = group;
    ctx->saved_data["act"] = act;
    ctx->saved_data["bias_rows"] = bias_rows;
    return y;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grads) {
    KernelTimer timer(kLinearBwd);
    const auto saved = ctx->get_saved_variables();
    const at::Tensor &x = saved[0], &w = saved[1], &y = saved[2];
    const int64_t group = ctx->saved_data["group"].toInt(), act = ctx->saved_data["act"].toInt();
    const bool bias_rows = ctx->saved_data["bias_rows"].toBool();
    at::Tensor gy = grads[0];
    if (!gy.defined()) return {at::Tensor(), at::Tensor(), at::Tensor(), at::Tensor(), at::Tensor()};
    gy = gy.contiguous();
    const int64_t r = x.size(0), o = w.size(0);
    const bool need_x = ctx->needs_input_grad(0), need_w = ctx->needs_input_grad(1);
    at::Tensor gx = need_x ? at::empty_like(x) : at::Tensor();
    at::Tensor gw = need_w ? at::empty({o, w.size(1)}, x.options()) : at::Tensor();
    at::Tensor gb = bias_rows ? at::zeros({r / group, o}, x.options()) : at::zeros({o}, x.options());
    at::Tensor dpre = at::empty({std::min(kBlock, r), o}, x.options());
    at::Tensor gb_block = bias_rows ? at::Tensor() : at::empty({o}, x.options());
    for (int64_t r0 = 0; r0 < r; r0 += kBlock) {
      const int64_t n = std::min(kBlock, r - r0);
      at::Tensor d = dpre.narrow(0, 0, n);
      AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "linear_act_backward", [&] {
        // A shared bias sums each block on its own first, then adds the block's sum.
        scalar_t* gbp = bias_rows ? gb.data_ptr<scalar_t>() : gb_block.zero_().data_ptr<scalar_t>();
        act_grad(gy.data_ptr<scalar_t>() + r0 * o, y.data_ptr<scalar_t>() + r0 * o,
                                d.data_ptr<scalar_t>(), gbp, r0, n, o, group, bias_rows, act);
      });
      if (!bias_rows) gb.add_(gb_block);
      if (need_x) {
        at::Tensor gxb = gx.narrow(0, r0, n);
        at::mm_out(gxb, d, w);
      }
      if (need_w) {
        if (r0 == 0) {
          at::mm_out(gw, d.t(), x.narrow(0, r0, n));
        } else {
          gw.addmm_(d.t(), x.narrow(0, r0, n));
        }
      }
    }
    return {gx, gw, gb, at::Tensor(), at::Tensor()};
  }
};

char* dup_message(const char* msg) {
  size_t n = std::strlen(msg);
  char* out = static_cast<char*>(std::malloc(n + 1));
  if (out != nullptr) std::memcpy(out, msg, n + 1);
  return out;
}

// Runs f() for an extern "C" entry point: its result, or `failed` with *err set to a malloc'd
// message when it throws (no exception crosses into Rust).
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

}  // namespace

extern "C" {

// Returns a new tensor (owned by the caller) or nullptr with *err set to a malloc'd message.
at::Tensor* flypipe_csr_matmul(const at::Tensor* h, const at::Tensor* w, const at::Tensor* wt,
                               char** err) {
  return guarded<at::Tensor*>(err, nullptr, [&] { return new at::Tensor(CsrMatmul::apply(*h, *w, *wt)); });
}

// The fused linear layer above; same ownership and error convention.
at::Tensor* flypipe_linear_act(const at::Tensor* x, const at::Tensor* w, const at::Tensor* bias, int64_t group,
                               int64_t act, char** err) {
  return guarded<at::Tensor*>(err, nullptr, [&] { return new at::Tensor(LinearAct::apply(*x, *w, *bias, group, act)); });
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

// tanh_f32 of n floats in place by the kernel of one instruction-set level (avx512f, fma,
// default), for the tests: 0 when it ran, -1 when this CPU lacks the level or the name is unknown.
int flypipe_tanh_f32_isa(const char* isa, float* y, int64_t n) {
  __builtin_cpu_init();
  const std::string name(isa);
  if (name == "avx512f" && __builtin_cpu_supports("avx512f")) {
    tanh_f32_avx512f(y, n);
  } else if (name == "fma" && __builtin_cpu_supports("fma")) {
    tanh_f32_fma(y, n);
  } else if (name == "default") {
    tanh_f32_default(y, n);
  } else {
    return -1;
  }
  return 0;
}

}  // extern "C"
