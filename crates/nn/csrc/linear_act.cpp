// Y = act(X W^T + bias) (LinearAct): a linear layer fused with its bias (optionally one row per
// group of rows: FlyGM's per-neuron descriptor term) and activation, as one libtorch custom
// autograd function, forward and backward, on our own register-blocked kernels.
//
// Why not libtorch's GEMM: f_psi's layers are [N*B, 32] x [32, 32], an inner dimension of 32.
// Blockwise at::mm_out then a pass for bias and activation ran at 38-53% of SGEMM (the roofline
// benchmark, 2026-12-24/25); the GEMM alone at this shape reaches 80-90%. Here a tile of MR rows
// x one panel of 2 vectors keeps its MR * 2 accumulators in registers over the whole inner
// dimension; the bias is the accumulators' first value and the activation is applied before the
// one store, so Y is written once and nothing else is.
//
// Every output element is summed in the same order on every instruction-set level: forward
// bias + x_0 w_0 + x_1 w_1 + ... (k in order, one multiply-add each); dX likewise over the
// outputs; dW and a shared bias's gradient per block of rows (rows in order within a block),
// then the blocks in order. With FMA (the avx512f and fma kernels) the two levels give the same
// bits; the baseline kernel (no FMA) rounds differently. Blocks are the unit of work for
// libtorch's intra-op threads, and the sums never depend on how blocks are shared out, so the
// result does not depend on the thread count either.
#include "kernels.h"

#include <torch/csrc/autograd/custom_function.h>
#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <type_traits>
#include <vector>

namespace {

using namespace flypipe;
using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

#define FLYPIPE_AI inline __attribute__((always_inline))

enum Act : int64_t { kIdentity = 0, kRelu = 1, kTanh = 2 };

// tanh of n floats in place, vectorised: tanh|x| = e / (e + 2) with e = expm1(2|x|), the sign
// put back, |x| > 9.5 taken as 9.5 (tanh rounds to 1 there). expm1(y): y = k ln2 + r with
// |r| <= ln2 / 2 (ln2 in two parts, so that k ln2 is exact), expm1(r) by its Taylor series to
// r^7, then 2^k (expm1(r) + 1) - 1 = 2^k expm1(r) + (2^k - 1). NaN stays NaN, +-0 and the
// infinities map as tanh does. Measured against tanh in double over every 37th positive float
// and its negative: at most 3.2 ulp off (libtorch's own tanh, Sleef's 1-ulp version, is 5x
// slower at f_psi's shape on AVX2). With FMA the products and sums contract to fused
// multiply-adds, so the baseline kernel's results differ in the last bits.
template <int BYTES>
FLYPIPE_AI typename Vec<float, BYTES>::type tanh_vec(typename Vec<float, BYTES>::type x) {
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
FLYPIPE_AI void tanh_rows(float* y, int64_t n) {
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

// The arguments of one forward call (row-major, contiguous): Y [R, O] = act(X [R, I] Wt + bias),
// Wt = W^T packed as [I, op] (op: O rounded up to the kernel's panel width, zeros beyond O);
// bias [O], or [R / group, O] with row r using row r / group.
template <typename T>
struct Fwd {
  const T* x;
  const T* wt;
  const T* bias;
  T* y;
  int64_t i, o, op, group;
  bool bias_rows;
  int64_t act;
};

// The arguments of one backward call: dY, Y [R, O], X [R, I]; W packed as [O, ip] (ip: I rounded
// up to the panel width, zeros beyond I). Out: dX [R, I] (or null); the per-row bias's gradient
// [R / group, O] (rows of a group never straddle two blocks), or each block's sum of a shared
// bias's gradient [blocks, O]; each block's dW, [blocks, O, ip] (or null).
template <typename T>
struct Bwd {
  const T* gy;
  const T* y;
  const T* x;
  const T* wp;
  T* gx;
  T* gb;
  T* part_b;
  T* part_w;
  int64_t i, o, ip, group;
  bool bias_rows;
  int64_t act;
};

// The kernels at one vector width. A tile is MR rows x one panel of NV vectors (P columns):
// MR * NV accumulators, NV vectors of the panel's row of B and one broadcast, within the
// registers (AVX-512: 16 + 2 + 1 of 32 zmm, 8 rows dividing f_psi's 32 outputs for dW, as fast
// as 12 rows within the VM's noise; AVX2 and SSE: 12 + 2 + 1 of 16).
template <typename T, int BYTES>
struct Dense {
  typedef typename Vec<T, BYTES>::type V;
  static constexpr int L = BYTES / sizeof(T);
  static constexpr int NV = 2;
  static constexpr int P = NV * L;
  static constexpr int MR = BYTES >= 64 ? 8 : 6;

  // The first n values at p (all L when n >= L), zeros beyond; and the store of as many.
  static FLYPIPE_AI V load_n(const T* p, int64_t n) {
    if (n >= L) return load<V>(p);
    V v{};
    if (n > 0) __builtin_memcpy(&v, p, n * sizeof(T));
    return v;
  }
  static FLYPIPE_AI void store_n(T* p, const V& v, int64_t n) {
    if (n >= L) {
      store(p, v);
    } else if (n > 0) {
      __builtin_memcpy(p, &v, n * sizeof(T));
    }
  }

  // acc[m][v] += a[m * am + k * ak] * b[k * ldb + v * L] for k = 0, 1, ..., kd - 1 in order.
  template <int M>
  static FLYPIPE_AI void mac(V (&acc)[M][NV], const T* a, int64_t am, int64_t ak, const T* b, int64_t ldb,
                             int64_t kd) {
    for (int64_t k = 0; k < kd; ++k) {
      V bv[NV];
#pragma GCC unroll 8
      for (int v = 0; v < NV; ++v) bv[v] = load<V>(b + k * ldb + v * L);
#pragma GCC unroll 16
      for (int m = 0; m < M; ++m) {
        // A scalar times a vector: GCC broadcasts it once per m, in the caller's instruction set
        // (a vector built from the scalar here, outside the target function, came out as one
        // masked broadcast per lane).
        const T av = a[m * am + k * ak];
#pragma GCC unroll 8
        for (int v = 0; v < NV; ++v) acc[m][v] = av * bv[v] + acc[m][v];
      }
    }
  }

  // Forward, rows [r, r + M), activation ACT.
  template <int M, int64_t ACT>
  static FLYPIPE_AI void fwd_tile(const Fwd<T>& f, int64_t r) {
    for (int64_t j0 = 0; j0 < f.o; j0 += P) {
      V acc[M][NV];
#pragma GCC unroll 16
      for (int m = 0; m < M; ++m) {
        const T* br = f.bias_rows ? f.bias + ((r + m) / f.group) * f.o : f.bias;
#pragma GCC unroll 8
        for (int v = 0; v < NV; ++v) acc[m][v] = load_n(br + j0 + v * L, f.o - j0 - v * L);
      }
      mac<M>(acc, f.x + r * f.i, f.i, 1, f.wt + j0, f.op, f.i);
#pragma GCC unroll 16
      for (int m = 0; m < M; ++m) {
#pragma GCC unroll 8
        for (int v = 0; v < NV; ++v) {
          V a = acc[m][v];
          if constexpr (ACT == kRelu) a = a > T(0) ? a : V{};
          store_n(f.y + (r + m) * f.o + j0 + v * L, a, f.o - j0 - v * L);
        }
      }
    }
    // tanh over the tile's rows (contiguous, still in L1): inside the tile, with its
    // accumulators live, tanh's temporaries spilled (2.6x the cost of the layer without it).
    if constexpr (ACT == kTanh) {
      if constexpr (std::is_same_v<T, float>) {
        tanh_rows<BYTES>(f.y + r * f.o, M * f.o);
      } else {
        for (int64_t e = r * f.o; e < (r + M) * f.o; ++e) f.y[e] = std::tanh(f.y[e]);
      }
    }
  }

  // dX, rows [r, r + M) (the block's rows lr.. in dp, dPre of the block).
  template <int M>
  static FLYPIPE_AI void dx_tile(const Bwd<T>& b, const T* dp, int64_t r, int64_t lr) {
    for (int64_t j0 = 0; j0 < b.i; j0 += P) {
      V acc[M][NV] = {};
      mac<M>(acc, dp + lr * b.o, b.o, 1, b.wp + j0, b.ip, b.o);
#pragma GCC unroll 16
      for (int m = 0; m < M; ++m) {
#pragma GCC unroll 8
        for (int v = 0; v < NV; ++v) store_n(b.gx + (r + m) * b.i + j0 + v * L, acc[m][v], b.i - j0 - v * L);
      }
    }
  }

  // dW rows [o0, o0 + M) over the block's n rows (xs: the block's X, ldx apart, readable to ip).
  template <int M>
  static FLYPIPE_AI void dw_tile(const Bwd<T>& b, const T* dp, const T* xs, int64_t ldx, int64_t n, int64_t o0,
                                 T* part) {
    for (int64_t j0 = 0; j0 < b.i; j0 += P) {
      V acc[M][NV] = {};
      mac<M>(acc, dp + o0, 1, b.o, xs + j0, ldx, n);
#pragma GCC unroll 16
      for (int m = 0; m < M; ++m) {
#pragma GCC unroll 8
        for (int v = 0; v < NV; ++v) store(part + (o0 + m) * b.ip + j0 + v * L, acc[m][v]);
      }
    }
  }

  // The last n < MR rows through the tile of exactly n rows.
  template <int M, int64_t ACT>
  static FLYPIPE_AI void fwd_rest(const Fwd<T>& f, int64_t r, int64_t n) {
    if constexpr (M > 0) {
      if (n == M) {
        fwd_tile<M, ACT>(f, r);
      } else {
        fwd_rest<M - 1, ACT>(f, r, n);
      }
    }
  }
  template <int M>
  static FLYPIPE_AI void dx_rest(const Bwd<T>& b, const T* dp, int64_t r, int64_t lr, int64_t n) {
    if constexpr (M > 0) {
      if (n == M) {
        dx_tile<M>(b, dp, r, lr);
      } else {
        dx_rest<M - 1>(b, dp, r, lr, n);
      }
    }
  }
  template <int M>
  static FLYPIPE_AI void dw_rest(const Bwd<T>& b, const T* dp, const T* xs, int64_t ldx, int64_t rows, int64_t o0,
                                 T* part, int64_t n) {
    if constexpr (M > 0) {
      if (n == M) {
        dw_tile<M>(b, dp, xs, ldx, rows, o0, part);
      } else {
        dw_rest<M - 1>(b, dp, xs, ldx, rows, o0, part, n);
      }
    }
  }

  // Forward of rows [r0, r1).
  template <int64_t ACT>
  static FLYPIPE_AI void forward_act(const Fwd<T>& f, int64_t r0, int64_t r1) {
    int64_t r = r0;
    for (; r + MR <= r1; r += MR) fwd_tile<MR, ACT>(f, r);
    if (r < r1) fwd_rest<MR - 1, ACT>(f, r, r1 - r);
  }
  static FLYPIPE_AI void forward(const Fwd<T>& f, int64_t r0, int64_t r1) {
    if (f.act == kRelu) {
      forward_act<kRelu>(f, r0, r1);
    } else if (f.act == kTanh) {
      forward_act<kTanh>(f, r0, r1);
    } else {
      forward_act<kIdentity>(f, r0, r1);
    }
  }

  // Backward of block `blk`, rows [r0, r0 + n): dPre into dp ([n, O]), the bias gradient, dX,
  // and the block's dW (xs: scratch of [n, ip] for X when I is not a whole number of panels).
  static FLYPIPE_AI void backward_block(const Bwd<T>& b, int64_t blk, int64_t r0, int64_t n, T* dp, T* xs) {
    const int64_t o = b.o;
    for (int64_t rr = 0; rr < n; ++rr) {
      const T* __restrict g = b.gy + (r0 + rr) * o;
      const T* __restrict y = b.y + (r0 + rr) * o;
      T* __restrict d = dp + rr * o;
      if (b.act == kRelu) {
        for (int64_t j = 0; j < o; ++j) d[j] = y[j] > T(0) ? g[j] : T(0);
      } else if (b.act == kTanh) {
        for (int64_t j = 0; j < o; ++j) d[j] = g[j] * (T(1) - y[j] * y[j]);
      } else {
        for (int64_t j = 0; j < o; ++j) d[j] = g[j];
      }
      T* __restrict gbr = b.bias_rows ? b.gb + ((r0 + rr) / b.group) * o : b.part_b + blk * o;
      for (int64_t j = 0; j < o; ++j) gbr[j] += d[j];
    }
    if (b.gx != nullptr) {
      int64_t lr = 0;
      for (; lr + MR <= n; lr += MR) dx_tile<MR>(b, dp, r0 + lr, lr);
      if (lr < n) dx_rest<MR - 1>(b, dp, r0 + lr, lr, n - lr);
    }
    if (b.part_w != nullptr) {
      const T* xb = b.x + r0 * b.i;
      int64_t ldx = b.i;
      if (b.i % P != 0) {
        for (int64_t rr = 0; rr < n; ++rr) {
          std::memcpy(xs + rr * b.ip, xb + rr * b.i, b.i * sizeof(T));
          std::memset(xs + rr * b.ip + b.i, 0, (b.ip - b.i) * sizeof(T));
        }
        xb = xs;
        ldx = b.ip;
      }
      T* part = b.part_w + blk * o * b.ip;
      int64_t o0 = 0;
      for (; o0 + MR <= o; o0 += MR) dw_tile<MR>(b, dp, xb, ldx, n, o0, part);
      if (o0 < o) dw_rest<MR - 1>(b, dp, xb, ldx, n, o0, part, o - o0);
    }
  }
};

// One kernel set per instruction-set level, picked at load time by the sparse kernel's rule
// (avx512f, else fma with AVX2, else the baseline), or for the calling thread by
// flypipe_linear_act_force (the tests and the benchmark). The fma level also needs AVX2 (the
// tanh's integer vectors); a CPU with FMA and no AVX2 (AMD's 2012-2014 cores) runs the baseline
// here while `cpu_isa` says fma, so its FlyGM results would not match other fma machines'.
template <typename T>
struct DenseKernels {
  const char* isa;
  int64_t panel;
  void (*forward)(const Fwd<T>&, int64_t, int64_t);
  void (*backward_block)(const Bwd<T>&, int64_t, int64_t, int64_t, T*, T*);
};

// The forward and backward entry points of one level: the Dense templates compiled for TARGET.
#define FLYPIPE_DENSE_LEVEL(T, SUFFIX, ISA, TARGET, BYTES)                                          \
  TARGET void dense_fwd_##SUFFIX##_##ISA(const Fwd<T>& f, int64_t r0, int64_t r1) {                 \
    Dense<T, BYTES>::forward(f, r0, r1);                                                            \
  }                                                                                                 \
  TARGET void dense_bwd_##SUFFIX##_##ISA(const Bwd<T>& b, int64_t blk, int64_t r0, int64_t n, T* dp, \
                                         T* xs) {                                                   \
    Dense<T, BYTES>::backward_block(b, blk, r0, n, dp, xs);                                         \
  }
#define FLYPIPE_NO_TARGET
#define FLYPIPE_DENSE_KERNELS(T, SUFFIX)                                                            \
  FLYPIPE_DENSE_LEVEL(T, SUFFIX, avx512f, __attribute__((target("avx512f"))), 64)                  \
  FLYPIPE_DENSE_LEVEL(T, SUFFIX, fma, __attribute__((target("avx2,fma"))), 32)                     \
  FLYPIPE_DENSE_LEVEL(T, SUFFIX, default, FLYPIPE_NO_TARGET, 16)                                   \
  const DenseKernels<T> dense_##SUFFIX[3] = {                                                      \
      {"avx512f", Dense<T, 64>::P, dense_fwd_##SUFFIX##_avx512f, dense_bwd_##SUFFIX##_avx512f},    \
      {"fma", Dense<T, 32>::P, dense_fwd_##SUFFIX##_fma, dense_bwd_##SUFFIX##_fma},                \
      {"default", Dense<T, 16>::P, dense_fwd_##SUFFIX##_default, dense_bwd_##SUFFIX##_default}};
FLYPIPE_DENSE_KERNELS(float, f32)
FLYPIPE_DENSE_KERNELS(double, f64)

// Whether this CPU can run level 0 (avx512f), 1 (fma with AVX2) or 2 (the baseline).
bool cpu_has(int level) {
  __builtin_cpu_init();
  if (level == 0) return __builtin_cpu_supports("avx512f");
  if (level == 1) return __builtin_cpu_supports("fma") && __builtin_cpu_supports("avx2");
  return true;
}
int pick_level() {
  for (int level = 0; level < 2; ++level) {
    if (cpu_has(level)) return level;
  }
  return 2;
}
const int picked_level = pick_level();
thread_local int forced_level = -1;
int dense_level() { return forced_level >= 0 ? forced_level : picked_level; }

// The f32 tanh on its own (flypipe_tanh_f32_isa), at each level's register width.
__attribute__((target("avx512f"))) void tanh_f32_avx512f(float* y, int64_t n) { tanh_rows<64>(y, n); }
__attribute__((target("avx2,fma"))) void tanh_f32_fma(float* y, int64_t n) { tanh_rows<32>(y, n); }
void tanh_f32_default(float* y, int64_t n) { tanh_rows<16>(y, n); }

// Rows per backward block: 128 (dPre and X of a block, 16 KiB each at 32 columns in f32, stay in
// L1 while dX and dW are formed), or whole groups of a per-row bias.
int64_t rows_per_block(bool bias_rows, int64_t group) {
  constexpr int64_t kRows = 128;
  return bias_rows ? std::max<int64_t>(1, kRows / group) * group : kRows;
}

template <typename T>
const DenseKernels<T>& kernels() {
  if constexpr (std::is_same_v<T, float>) {
    return dense_f32[dense_level()];
  } else {
    return dense_f64[dense_level()];
  }
}

// out[j] = sum over b of parts[b * n + j], b in order (the blocks' partial sums).
template <typename T>
void sum_blocks(const T* parts, int64_t blocks, int64_t n, T* out) {
  std::fill(out, out + n, T(0));
  for (int64_t b = 0; b < blocks; ++b) {
    for (int64_t j = 0; j < n; ++j) out[j] += parts[b * n + j];
  }
}

int64_t round_up(int64_t n, int64_t m) { return (n + m - 1) / m * m; }

template <typename T>
at::Tensor forward_cpu(const at::Tensor& x, const at::Tensor& w, const at::Tensor& bias, int64_t group, int64_t act) {
  const DenseKernels<T>& k = kernels<T>();
  const int64_t r = x.size(0), i = x.size(1), o = w.size(0), op = round_up(o, k.panel);
  // W^T packed [I, op].
  at::Tensor wt = at::zeros({i, op}, x.options());
  wt.narrow(1, 0, o).copy_(w.t());
  at::Tensor y = at::empty({r, o}, x.options());
  const Fwd<T> f{x.data_ptr<T>(), wt.data_ptr<T>(), bias.data_ptr<T>(), y.data_ptr<T>(), i, o, op, group,
                 bias.dim() == 2, act};
  // Tasks of at least 128 rows and about 64 k multiply-adds (rows are independent: the split
  // changes nothing in the result).
  const int64_t grain = std::max<int64_t>(128, 65536 / std::max<int64_t>(1, i * o) / 128 * 128);
  at::parallel_for(0, r, grain, [&](int64_t r0, int64_t r1) { k.forward(f, r0, r1); });
  return y;
}

// Returns dX (undefined unless need_x), dW (unless need_w) and dbias.
template <typename T>
std::tuple<at::Tensor, at::Tensor, at::Tensor> backward_cpu(const at::Tensor& gy, const at::Tensor& y,
                                                            const at::Tensor& x, const at::Tensor& w, int64_t group,
                                                            bool bias_rows, int64_t act, bool need_x, bool need_w) {
  const DenseKernels<T>& k = kernels<T>();
  const int64_t r = x.size(0), i = x.size(1), o = w.size(0), ip = round_up(i, k.panel);
  const int64_t rows = rows_per_block(bias_rows, group), blocks = (r + rows - 1) / rows;
  // W packed [O, ip].
  at::Tensor wp = at::zeros({o, ip}, x.options());
  wp.narrow(1, 0, i).copy_(w);
  at::Tensor gx = need_x ? at::empty_like(x) : at::Tensor();
  at::Tensor gb = bias_rows ? at::zeros({r / group, o}, x.options()) : at::Tensor();
  at::Tensor part_b = bias_rows ? at::Tensor() : at::zeros({blocks, o}, x.options());
  at::Tensor part_w = need_w ? at::empty({blocks, o, ip}, x.options()) : at::Tensor();
  const Bwd<T> b{gy.data_ptr<T>(),
                 y.data_ptr<T>(),
                 x.data_ptr<T>(),
                 wp.data_ptr<T>(),
                 need_x ? gx.data_ptr<T>() : nullptr,
                 bias_rows ? gb.data_ptr<T>() : nullptr,
                 bias_rows ? nullptr : part_b.data_ptr<T>(),
                 need_w ? part_w.data_ptr<T>() : nullptr,
                 i,
                 o,
                 ip,
                 group,
                 bias_rows,
                 act};
  at::parallel_for(0, blocks, 1, [&](int64_t b0, int64_t b1) {
    std::vector<T> dp(rows * o), xs(i % k.panel != 0 ? rows * ip : 0);
    for (int64_t blk = b0; blk < b1; ++blk) {
      const int64_t r0 = blk * rows;
      k.backward_block(b, blk, r0, std::min(rows, r - r0), dp.data(), xs.data());
    }
  });
  // The blocks' sums, in block order.
  at::Tensor gw;
  if (need_w) {
    at::Tensor whole = at::empty({o, ip}, x.options());
    sum_blocks(part_w.data_ptr<T>(), blocks, o * ip, whole.data_ptr<T>());
    gw = whole.narrow(1, 0, i).contiguous();
  }
  if (!bias_rows) {
    gb = at::empty({o}, x.options());
    sum_blocks(part_b.data_ptr<T>(), blocks, o, gb.data_ptr<T>());
  }
  return {gx, gw, gb};
}

struct LinearAct : public torch::autograd::Function<LinearAct> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& x_in, const at::Tensor& w,
                            const at::Tensor& bias_in, int64_t group, int64_t act) {
    TORCH_CHECK(x_in.dim() == 2 && w.dim() == 2 && x_in.size(1) == w.size(1), "linear_act: X is ", x_in.sizes(),
                ", W is ", w.sizes());
    TORCH_CHECK(act == kIdentity || act == kRelu || act == kTanh, "linear_act: unknown activation ", act);
    TORCH_CHECK(x_in.scalar_type() == at::kFloat || x_in.scalar_type() == at::kDouble,
                "linear_act: X is ", x_in.scalar_type(), " (f32 or f64 only)");
    TORCH_CHECK(w.scalar_type() == x_in.scalar_type() && bias_in.scalar_type() == x_in.scalar_type(),
                "linear_act: X, W and bias differ in type");
    KernelTimer timer(kLinearFwd);
    const at::Tensor x = x_in.contiguous();
    const at::Tensor bias = bias_in.contiguous();
    const int64_t r = x.size(0), o = w.size(0);
    const bool bias_rows = bias.dim() == 2;
    TORCH_CHECK(bias_rows ? (group > 0 && bias.size(0) * group == r && bias.size(1) == o)
                          : (bias.dim() == 1 && bias.size(0) == o),
                "linear_act: bias ", bias.sizes(), " does not fit ", r, " rows of ", o, " (group ", group, ")");
    at::Tensor y = x.scalar_type() == at::kFloat ? forward_cpu<float>(x, w, bias, group, act)
                                                 : forward_cpu<double>(x, w, bias, group, act);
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
    const bool need_x = ctx->needs_input_grad(0), need_w = ctx->needs_input_grad(1);
    auto [gx, gw, gb] = x.scalar_type() == at::kFloat
                            ? backward_cpu<float>(gy, y, x, w, group, bias_rows, act, need_x, need_w)
                            : backward_cpu<double>(gy, y, x, w, group, bias_rows, act, need_x, need_w);
    return {gx, gw, gb, at::Tensor(), at::Tensor()};
  }
};

}  // namespace

extern "C" {

// The fused linear layer above; returns a new tensor (owned by the caller) or nullptr with *err
// set to a malloc'd message.
at::Tensor* flypipe_linear_act(const at::Tensor* x, const at::Tensor* w, const at::Tensor* bias, int64_t group,
                               int64_t act, char** err) {
  return guarded<at::Tensor*>(err, nullptr, [&] { return new at::Tensor(LinearAct::apply(*x, *w, *bias, group, act)); });
}

// Makes the calling thread's fused layers run the kernels of one instruction-set level (avx512f,
// fma, default), or the one picked at load time (nullptr or ""): 0, or -1 when this CPU lacks the
// level or the name is unknown (nothing changes then).
int flypipe_linear_act_force(const char* isa) {
  const std::string name(isa == nullptr ? "" : isa);
  if (name.empty()) {
    forced_level = -1;
    return 0;
  }
  for (int level = 0; level < 3; ++level) {
    if (name == dense_f32[level].isa) {
      if (!cpu_has(level)) return -1;
      forced_level = level;
      return 0;
    }
  }
  return -1;
}

// The instruction-set level the calling thread's fused layers use.
const char* flypipe_linear_act_isa() { return dense_f32[dense_level()].isa; }

// tanh_f32 of n floats in place by the kernel of one instruction-set level (avx512f, fma,
// default), for the tests: 0 when it ran, -1 when this CPU lacks the level or the name is unknown.
int flypipe_tanh_f32_isa(const char* isa, float* y, int64_t n) {
  const std::string name(isa);
  if (name == "avx512f" && cpu_has(0)) {
    tanh_f32_avx512f(y, n);
  } else if (name == "fma" && cpu_has(1)) {
    tanh_f32_fma(y, n);
  } else if (name == "default") {
    tanh_f32_default(y, n);
  } else {
    return -1;
  }
  return 0;
}

}  // extern "C"
