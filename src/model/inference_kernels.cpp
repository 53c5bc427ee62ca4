// SPDX-License-Identifier: BSD-3-Clause
#include "model/inference_kernels.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <cstring>

#include <omp.h>
#include <oneapi/dnnl/dnnl.h>

#include <pcl_hfl/exceptions.h>

#include "model/bfloat16.h"
#include "model/inference_threads.h"

// oneDNN exports its bf16 x bf16 -> float32 GEMM (DNNL_API, src/cpu/gemm/gemm.hpp) without declaring it in the
// public header of the 2.x series; the signature mirrors dnnl_sgemm with uint16_t bf16 operands.
extern "C" dnnl_status_t dnnl_gemm_bf16bf16f32(char transa, char transb, dnnl_dim_t M, dnnl_dim_t N, dnnl_dim_t K,
                                               float alpha, const std::uint16_t* A, dnnl_dim_t lda,
                                               const std::uint16_t* B, dnnl_dim_t ldb, float beta, float* C,
                                               dnnl_dim_t ldc);

namespace pcl_hfl {
namespace model {
namespace {

// GCC/Clang vector types: one AVX-512 register in the avx512f clone, two or four narrower ones in the others. Only
// internal, always inlined functions pass them, so the warning that their calling convention differs between
// instruction sets (-Wpsabi) does not apply.
#pragma GCC diagnostic ignored "-Wpsabi"
typedef float Vec __attribute__((vector_size(64)));     // 16 floats
typedef float HalfVec __attribute__((vector_size(32)));  // 8 floats, for heads of 8 channels
typedef std::int32_t IVec __attribute__((vector_size(64)));
constexpr int kLanes = 16;
template <typename V>
inline V load(const float* p) {
  V v;
  std::memcpy(&v, p, sizeof(v));
  return v;
}
template <typename V>
inline void store(float* p, V v) {
  std::memcpy(p, &v, sizeof(v));
}

/** e^c = 2^n e^r for c clamped to [-87, 88] and n an integer nearest c / ln 2: Cephes' polynomial after a Cody-Waite
 *  reduction, on a float or on 16 lanes (\p F float or Vec). Returns e^r. */
template <typename F>
inline F expReduced(F c, F n) {
  const F r = c - n * 0.693359375f + n * 2.12194440e-4f;
  F p = F{} + 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  return p * r * r + r + 1.0f;
}

/** expf to ~2 ulp; 0 below -87 (masked logits: exp(-1000) is 0 in the official float32 softmax too); NaN stays NaN. */
inline float expApprox(float x) {
  // Clamped with the constant first, so that a NaN becomes -87 here (a NaN converted to int is undefined; UBSan found
  // the shift below fed by one) and comes back as NaN at the end.
  const float c = std::min(88.0f, std::max(-87.0f, x));
  const float n = __builtin_floorf(c * 1.44269504088896341f + 0.5f);
  const std::uint32_t bits = static_cast<std::uint32_t>(static_cast<std::int32_t>(n) + 127) << 23;
  const float y = expReduced(c, n) * __builtin_bit_cast(float, bits);
  return x < -87.0f ? 0.0f : (x == x ? y : x);
}

/** expApprox on 16 lanes; n is rounded to nearest by the 1.5 * 2^23 trick instead of floor(y + 0.5) (they differ
 *  only at ties, where r then lies at the other end of its range: the same accuracy). */
inline Vec expApprox(Vec x) {
  const Vec lo = Vec{} - 87.0f, hi = Vec{} + 88.0f, zero = {};
  Vec c = x < lo ? lo : x;
  c = c > hi ? hi : c;
  c = x == x ? c : lo;
  const Vec magic = Vec{} + 12582912.0f;  // 1.5 * 2^23: adding and subtracting rounds to an integer
  const Vec n = (c * 1.44269504088896341f + magic) - magic;
  const IVec bits = (__builtin_convertvector(n, IVec) + 127) << 23;
  const Vec y = expReduced(c, n) * __builtin_bit_cast(Vec, bits);
  return x < lo ? zero : (x == x ? y : x);
}

/** out[c0 .. c0 + lanes) = sum_j p[j] v[j][c0 ..]: four partial sums over j (one chain of T dependent FMAs was
 *  the kernel's critical path). */
template <typename V>
inline void weightedRows(const float* __restrict p, const float* __restrict v, std::int64_t T, std::int64_t d,
                         float* __restrict out) {
  V a0 = {}, a1 = {}, a2 = {}, a3 = {};
  std::int64_t j = 0;
  for (; j + 4 <= T; j += 4) {
    a0 += p[j] * load<V>(v + j * d);
    a1 += p[j + 1] * load<V>(v + (j + 1) * d);
    a2 += p[j + 2] * load<V>(v + (j + 2) * d);
    a3 += p[j + 3] * load<V>(v + (j + 3) * d);
  }
  for (; j < T; ++j) a0 += p[j] * load<V>(v + j * d);
  store(out, (a0 + a1) + (a2 + a3));
}

/** GELU(x) = x/2 (1 + erf(x / sqrt 2)) in place (nn.GELU's exact form), with erf from Abramowitz & Stegun 7.1.26
 *  (|error| <= 1.5e-7, about float32's rounding of the result): 16 lanes at a time. */
PCL_HFL_CLONES
void geluRows(float* __restrict x, std::int64_t n) {
  auto gelu = [](Vec v) {
    const Vec z = v * 0.70710678118654752f;
    const Vec a = z < 0.0f ? -z : z;
    const Vec t = 1.0f / (1.0f + 0.3275911f * a);
    const Vec p = t * (0.254829592f + t * (-0.284496736f + t * (1.421413741f + t * (-1.453152027f + t * 1.061405429f))));
    const Vec e = 1.0f - p * expApprox(-(a * a));  // erf(|z|)
    return 0.5f * v * (1.0f + (z < 0.0f ? -e : e));
  };
  std::int64_t i = 0;
  for (; i + kLanes <= n; i += kLanes) store(x + i, gelu(load<Vec>(x + i)));
  if (i < n) {
    Vec tail = {};
    std::memcpy(&tail, x + i, static_cast<std::size_t>(n - i) * sizeof(float));
    tail = gelu(tail);
    std::memcpy(x + i, &tail, static_cast<std::size_t>(n - i) * sizeof(float));
  }
}

/** LayerNorm of rows [first, last) of width C: mean and variance in two passes with 16 partial sums each. */
PCL_HFL_CLONES
void layerNormRows(const float* __restrict x, const float* __restrict w, const float* __restrict b, std::int64_t C,
                   float eps, std::int64_t first, std::int64_t last, const float* __restrict skip,
                   float* __restrict out) {
  const std::int64_t full = C / kLanes * kLanes;
  auto sumLanes = [](Vec v) {
    float t = 0.0f;
    for (int l = 0; l < kLanes; ++l) t += v[l];
    return t;
  };
  for (std::int64_t r = first; r < last; ++r) {
    const float* __restrict xr = x + r * C;
    float* __restrict o = out + r * C;
    Vec acc = {};
    for (std::int64_t c = 0; c < full; c += kLanes) acc += load<Vec>(xr + c);
    float sum = sumLanes(acc);
    for (std::int64_t c = full; c < C; ++c) sum += xr[c];
    const float mean = sum / static_cast<float>(C);
    Vec sq = {};
    for (std::int64_t c = 0; c < full; c += kLanes) {
      const Vec dv = load<Vec>(xr + c) - mean;
      sq += dv * dv;
    }
    float var = sumLanes(sq);
    for (std::int64_t c = full; c < C; ++c) var += (xr[c] - mean) * (xr[c] - mean);
    const float rstd = 1.0f / std::sqrt(var / static_cast<float>(C) + eps);
    if (skip) {
      const float* __restrict sr = skip + r * C;
      for (std::int64_t c = 0; c < full; c += kLanes)
        store(o + c, load<Vec>(sr + c) + ((load<Vec>(xr + c) - mean) * rstd * load<Vec>(w + c) + load<Vec>(b + c)));
      for (std::int64_t c = full; c < C; ++c) o[c] = sr[c] + ((xr[c] - mean) * rstd * w[c] + b[c]);
      continue;
    }
    for (std::int64_t c = 0; c < full; c += kLanes)
      store(o + c, (load<Vec>(xr + c) - mean) * rstd * load<Vec>(w + c) + load<Vec>(b + c));
    for (std::int64_t c = full; c < C; ++c) o[c] = (xr[c] - mean) * rstd * w[c] + b[c];
  }
}

PCL_HFL_CLONES
void depthwiseRows(const float* __restrict x, const std::int32_t* __restrict idx, const float* __restrict w,
                   std::int64_t N, std::int64_t C, std::int64_t first, std::int64_t last, float* __restrict out) {
  for (std::int64_t n = first; n < last; ++n) {
    float* __restrict o = out + n * C;
    std::fill(o, o + C, 0.0f);
    for (int k = 0; k < 27; ++k) {
      const std::int64_t j = idx[n * 27 + k];
      if (j >= N) continue;  // missing neighbour: the zero row
      const float* __restrict xr = x + j * C;
      const float* __restrict wk = w + k * C;
      for (std::int64_t c = 0; c < C; ++c) o[c] += wk[c] * xr[c];
    }
  }
}

/** RPE bias of row i of a window for all heads at once, (T, H): for token j the sum of the three per-axis table rows
 *  a*R + clamp(xyz_i - xyz_j, -bound, bound) + bound (each row holds every head's entry side by side, so one pair
 *  costs three row loads instead of three gathers per head); 0 in the relay token's row and column. */
PCL_HFL_CLONES
void rpeBiasRow(const float* __restrict table, std::int64_t R, std::int64_t bound, bool relay,
                const std::int64_t* __restrict xyz, std::int64_t i, std::int64_t T, std::int64_t H,
                float* __restrict bias) {
  const std::int64_t* xi = xyz + i * 3;
  for (std::int64_t j = 0; j < T; ++j) {
    float* __restrict o = bias + j * H;
    if (relay && (i == 0 || j == 0)) {
      std::fill(o, o + H, 0.0f);
      continue;
    }
    const std::int64_t* xj = xyz + j * 3;
    auto row = [&](int a) {
      return table + (a * R + std::min(std::max(xi[a] - xj[a], -bound), bound) + bound) * H;
    };
    const float* __restrict t0 = row(0);
    const float* __restrict t1 = row(1);
    const float* __restrict t2 = row(2);
#pragma omp simd
    for (std::int64_t h = 0; h < H; ++h) o[h] = t0[h] + t1[h] + t2[h];
  }
}

/** Row i of every head of one window: s = (scale * q_i) K^T + bias + mask, softmax, o_i = s V.
 *  \param q row i of the window's qkv (heads side by side), \param kt (H, d, T) keys transposed, \param v (H, T, d),
 *  \param bias (T, H) RPE bias of the token pairs (i, j) or nullptr, \param s scratch of T floats, \param o (H * d),
 *  \param probs nullptr, or where head h's probabilities go: probs + h * T * T (row i of the window's (H, T, T)).
 *  Written on vector types: GCC left the softmax scalar and ran the products as chains of dependent FMAs through
 *  memory (2.9x slower on the full model's windows). */
PCL_HFL_CLONES
void attendRow(const float* __restrict q, const float* __restrict kt, const float* __restrict v, std::int64_t H,
               std::int64_t T, std::int64_t d, float scale, const float* __restrict bias, const float* __restrict mask,
               float* __restrict s, float* __restrict o, float* __restrict probs) {
  for (std::int64_t h = 0; h < H; ++h) {
    const float* __restrict qh = q + h * d;
    const float* __restrict kh = kt + h * d * T;
    // Scores, 64 keys at a time in four registers along the channels (per key the same order of sums).
    std::int64_t j0 = 0;
    for (; j0 + 4 * kLanes <= T; j0 += 4 * kLanes) {
      Vec a0 = {}, a1 = {}, a2 = {}, a3 = {};
      for (std::int64_t c = 0; c < d; ++c) {
        const float qc = qh[c] * scale;
        const float* __restrict k = kh + c * T + j0;
        a0 += qc * load<Vec>(k);
        a1 += qc * load<Vec>(k + kLanes);
        a2 += qc * load<Vec>(k + 2 * kLanes);
        a3 += qc * load<Vec>(k + 3 * kLanes);
      }
      store(s + j0, a0);
      store(s + j0 + kLanes, a1);
      store(s + j0 + 2 * kLanes, a2);
      store(s + j0 + 3 * kLanes, a3);
    }
    for (; j0 + kLanes <= T; j0 += kLanes) {
      Vec a = {};
      for (std::int64_t c = 0; c < d; ++c) a += (qh[c] * scale) * load<Vec>(kh + c * T + j0);
      store(s + j0, a);
    }
    for (std::int64_t j = j0; j < T; ++j) {
      float a = 0.0f;
      for (std::int64_t c = 0; c < d; ++c) a += (qh[c] * scale) * kh[c * T + j];
      s[j] = a;
    }
    if (bias) {
#pragma omp simd
      for (std::int64_t j = 0; j < T; ++j) s[j] += bias[j * H + h];
    }
    if (mask) {
#pragma omp simd
      for (std::int64_t j = 0; j < T; ++j) s[j] += mask[j];
    }
    // Softmax: max, exp and sum 16 lanes at a time.
    const std::int64_t full = T / kLanes * kLanes;
    Vec mv = Vec{} - 3.4e38f;
    for (std::int64_t j = 0; j < full; j += kLanes) { const Vec x = load<Vec>(s + j); mv = mv > x ? mv : x; }
    float m = -3.4e38f;
    for (int l = 0; l < kLanes; ++l) m = std::max(m, mv[l]);
    for (std::int64_t j = full; j < T; ++j) m = std::max(m, s[j]);
    Vec sv = {};
    for (std::int64_t j = 0; j < full; j += kLanes) { const Vec e = expApprox(load<Vec>(s + j) - m); store(s + j, e); sv += e; }
    float sum = 0.0f;
    for (int l = 0; l < kLanes; ++l) sum += sv[l];
    for (std::int64_t j = full; j < T; ++j) { s[j] = expApprox(s[j] - m); sum += s[j]; }
    const float inv = 1.0f / sum;
    for (std::int64_t j = 0; j < T; ++j) s[j] *= inv;
    if (probs) std::copy(s, s + T, probs + h * T * T);
    // Output: the probabilities times the values, a register of channels at a time.
    float* __restrict out = o + h * d;
    const float* __restrict vh = v + h * T * d;
    std::int64_t c0 = 0;
    for (; c0 + kLanes <= d; c0 += kLanes) weightedRows<Vec>(s, vh + c0, T, d, out + c0);
    for (; c0 + kLanes / 2 <= d; c0 += kLanes / 2) weightedRows<HalfVec>(s, vh + c0, T, d, out + c0);
    for (std::int64_t c = c0; c < d; ++c) {
      float a = 0.0f;
      for (std::int64_t j = 0; j < T; ++j) a += s[j] * vh[j * d + c];
      out[c] = a;
    }
  }
}


/** float32 rows -> bf16 (model/bfloat16.h), vectorised. */
PCL_HFL_CLONES void toBf16Rows(const float* src, std::int64_t lds, std::int64_t M, std::int64_t K, std::uint16_t* dst) {
  for (std::int64_t r = 0; r < M; ++r) {
    const float* row = src + r * lds;
    std::uint16_t* out = dst + r * K;
#pragma omp simd
    for (std::int64_t j = 0; j < K; ++j) out[j] = model::toBf16(row[j]);
  }
}

/** oneDNN registers every JIT kernel it generates with VTune's ITT API by default: 12 % of a one-shot describe's
 *  time went there. Off unless the user asks for it (DNNL_JIT_PROFILE). */
[[maybe_unused]] const bool g_no_jit_profiling = [] {
  if (!std::getenv("DNNL_JIT_PROFILE")) dnnl_set_jit_profiling_flags(0);
  return true;
}();

/** Set inside parallel regions (where nothing may throw) when a oneDNN product fails; the entry points throw. */
std::atomic<bool> g_product_failed{false};

void throwIfProductFailed() {
  if (g_product_failed.exchange(false)) throw ModelError("a oneDNN matrix product failed (invalid shapes or memory)");
}

std::vector<float> fromBf16(const std::uint16_t* v, std::int64_t n) {
  std::vector<float> out(static_cast<std::size_t>(n));
  for (std::int64_t i = 0; i < n; ++i) {
    const std::uint32_t u = static_cast<std::uint32_t>(v[i]) << 16;
    std::memcpy(&out[static_cast<std::size_t>(i)], &u, sizeof(u));
  }
  return out;
}

/** Whether oneDNN multiplies bf16 on this CPU (it needs AVX-512; a 1x1x1 product tells). */
bool bf16ProductsNative() {
  static const bool native = [] {
    const std::uint16_t one = 0x3f80;  // 1.0 in bf16
    float c = 0.0f;
    return dnnl_gemm_bf16bf16f32('N', 'N', 1, 1, 1, 1.0f, &one, 1, &one, 1, 0.0f, &c, 1) == dnnl_success && c == 1.0f;
  }();
  return native;
}

/** C (M, N) = op(A) op(B) + beta C over bf16 operands (\p a_size, \p b_size stored values each) with float32
 *  accumulation: oneDNN's bf16 product, or where it has none (PCL_HFL_BF16_EMULATION) the same rounded operands
 *  multiplied in float32. */
dnnl_status_t gemmBf16(char ta, char tb, std::int64_t M, std::int64_t N, std::int64_t K, const std::uint16_t* a,
                       std::int64_t lda, std::int64_t a_size, const std::uint16_t* b, std::int64_t ldb,
                       std::int64_t b_size, float beta, float* c, std::int64_t ldc) {
  if (bf16ProductsNative()) return dnnl_gemm_bf16bf16f32(ta, tb, M, N, K, 1.0f, a, lda, b, ldb, beta, c, ldc);
  const std::vector<float> af = fromBf16(a, a_size), bf = fromBf16(b, b_size);
  return dnnl_sgemm(ta, tb, M, N, K, 1.0f, af.data(), lda, bf.data(), ldb, beta, c, ldc);
}

/** C (M, N) = A (M, K) B [+ bias] [+ C] on the calling thread, row-major with the leading dimensions given; bf16
 *  weights multiply A rounded to bf16 (\p scratch: M*K values) with float32 accumulation. Inside a parallel region
 *  oneDNN runs the product on the calling thread. */
void productRows(const float* a, std::int64_t lda, std::int64_t M, const ProductWeights& b, const float* bias,
                 float* c, std::int64_t ldc, bool accumulate, std::vector<std::uint16_t>& scratch) {
  const std::int64_t K = b.K, N = b.N;
  if (M <= 0 || N <= 0) return;
  float beta = accumulate ? 1.0f : 0.0f;
  if (bias) {
    for (std::int64_t r = 0; r < M; ++r) {
      float* row = c + r * ldc;
      if (accumulate)
        for (std::int64_t j = 0; j < N; ++j) row[j] += bias[j];
      else
        std::memcpy(row, bias, static_cast<std::size_t>(N) * sizeof(float));
    }
    beta = 1.0f;
  }
  if (K == 0) {
    if (beta == 0.0f)
      for (std::int64_t r = 0; r < M; ++r) std::memset(c + r * ldc, 0, static_cast<std::size_t>(N) * sizeof(float));
    return;
  }
  const char tb = b.transposed ? 'T' : 'N';
  const std::int64_t ldb = b.transposed ? K : N;
  dnnl_status_t status = dnnl_success;
  if (!b.bf16) {
    status = dnnl_sgemm('N', tb, M, N, K, 1.0f, a, lda, static_cast<const float*>(b.data), ldb, beta, c, ldc);
  } else {
    scratch.resize(static_cast<std::size_t>(M * K));
    toBf16Rows(a, lda, M, K, scratch.data());
    status = gemmBf16('N', tb, M, N, K, scratch.data(), K, M * K, static_cast<const std::uint16_t*>(b.data), ldb,
                      K * N, beta, c, ldc);
  }
  if (status != dnnl_success) g_product_failed = true;
}

/** Threads for \p units independent pieces of work: kernelThreads(), one inside a parallel region. */
int threadsFor(std::int64_t units) {
  return static_cast<int>(
      std::max<std::int64_t>(1, std::min<std::int64_t>(omp_in_parallel() ? 1 : kernelThreads(), units)));
}

/** Rows [0, rows) in blocks over the threads: at most about 1 MiB of \p width floats per block (at least 16 rows) and
 *  at least one block per thread (the pyramid's coarse levels hold a few hundred rows). \p fn(first, n, buffer,
 *  scratch) gets a per-thread buffer of n x width floats and the bf16 scratch of productRows. */
template <typename Fn>
void forRowBlocks(std::int64_t rows, std::int64_t width, const Fn& fn) {
  const std::int64_t most = std::max<std::int64_t>(16, (std::int64_t(1) << 18) / std::max<std::int64_t>(width, 1));
  const std::int64_t per_thread = (rows + kernelThreads() - 1) / kernelThreads();
  const std::int64_t block = std::max<std::int64_t>(1, std::min(most, per_thread));
  const std::int64_t blocks = (rows + block - 1) / block;
#pragma omp parallel num_threads(threadsFor(blocks))
  {
    std::vector<float> buffer(static_cast<std::size_t>(std::min(block, rows) * width));
    std::vector<std::uint16_t> scratch;
#pragma omp for schedule(static)
    for (std::int64_t bi = 0; bi < blocks; ++bi) {
      const std::int64_t first = bi * block;
      fn(first, std::min(block, rows - first), buffer.data(), scratch);
    }
  }
}

}  // namespace

void toBf16(const float* src, std::int64_t n, std::uint16_t* dst) { toBf16Rows(src, n, 1, n, dst); }

void linearInto(const float* x, std::int64_t ldx, std::int64_t M, const ProductWeights& w, const float* bias,
                float* out, std::int64_t ldo, bool accumulate) {
  // The rows split over the threads, at least 64 each (smaller parts cost more in packing than they gain).
#pragma omp parallel num_threads(threadsFor(M / 64))
  {
    const int t = omp_get_thread_num(), n = omp_get_num_threads();
    const std::int64_t first = M * t / n, last = M * (t + 1) / n;
    std::vector<std::uint16_t> scratch;
    productRows(x + first * ldx, ldx, last - first, w, bias, out + first * ldo, ldo, accumulate, scratch);
  }
  throwIfProductFailed();
}

void gemm(bool transa, bool transb, std::int64_t M, std::int64_t N, std::int64_t K, const float* a, std::int64_t lda,
          const float* b, std::int64_t ldb, float* c, std::int64_t ldc, bool accumulate, bool bf16) {
  if (M <= 0 || N <= 0) return;
  const float beta = accumulate ? 1.0f : 0.0f;
  if (K <= 0) {
    if (!accumulate)
      for (std::int64_t r = 0; r < M; ++r) std::memset(c + r * ldc, 0, static_cast<std::size_t>(N) * sizeof(float));
    return;
  }
  const char ta = transa ? 'T' : 'N', tb = transb ? 'T' : 'N';
  dnnl_status_t status;
  if (!bf16) {
    status = dnnl_sgemm(ta, tb, M, N, K, 1.0f, a, lda, b, ldb, beta, c, ldc);
  } else {
    // The stored matrices, packed (their width becomes their leading dimension) and rounded.
    const std::int64_t a_rows = transa ? K : M, a_cols = transa ? M : K;
    const std::int64_t b_rows = transb ? N : K, b_cols = transb ? K : N;
    std::vector<std::uint16_t> ab(static_cast<std::size_t>(a_rows * a_cols));
    std::vector<std::uint16_t> bb(static_cast<std::size_t>(b_rows * b_cols));
    toBf16Rows(a, lda, a_rows, a_cols, ab.data());
    toBf16Rows(b, ldb, b_rows, b_cols, bb.data());
    status = gemmBf16(ta, tb, M, N, K, ab.data(), a_cols, a_rows * a_cols, bb.data(), b_cols, b_rows * b_cols, beta,
                      c, ldc);
  }
  if (status != dnnl_success) throw ModelError("a oneDNN matrix product failed (invalid shapes or memory)");
}

void productTransposed(const float* a, std::int64_t M, std::int64_t K, const float* b, std::int64_t N, float alpha,
                       float* out) {
  if (M <= 0 || N <= 0) return;
#pragma omp parallel num_threads(threadsFor(M / 16))
  {
    const int t = omp_get_thread_num(), n = omp_get_num_threads();
    const std::int64_t first = M * t / n, last = M * (t + 1) / n;
    if (last > first &&
        dnnl_sgemm('N', 'T', last - first, N, K, alpha, a + first * K, K, b, K, 0.0f, out + first * N, N) != dnnl_success)
      g_product_failed = true;
  }
  throwIfProductFailed();
}

void product(const float* a, std::int64_t M, std::int64_t K, const float* b, std::int64_t N, float* out) {
  ProductWeights w;
  w.data = b;
  w.K = K;
  w.N = N;
  linearInto(a, K, M, w, nullptr, out, N);
}

void layerNorm(const float* x, std::int64_t rows, std::int64_t C, const float* weight, const float* bias, float eps,
               const float* skip, float* out) {
  const std::int64_t block = 64;  // rows per task
  const std::int64_t blocks = (rows + block - 1) / block;
#pragma omp parallel for schedule(static) num_threads(threadsFor(blocks))
  for (std::int64_t bi = 0; bi < blocks; ++bi)
    layerNormRows(x, weight, bias, C, eps, bi * block, std::min(rows, (bi + 1) * block), skip, out);
}

void gelu(float* x, std::int64_t n) { geluRows(x, n); }

void mlpInto(const float* x, std::int64_t M, const ProductWeights& p1, const float* b1, const ProductWeights& p2,
             const float* b2, float* out, bool accumulate, const RowNorm& norm) {
  const std::int64_t C = p1.K, hidden = p1.N, cout = p2.N;
  if (p2.K != hidden) throw InvalidInputError("mlp: the second product's inputs differ from the first's outputs");
  // Each block's hidden activations (and its normalized input rows) stay in cache between the two products; a block
  // reads its rows before it writes them, so out may be x itself.
  forRowBlocks(M, hidden, [&](std::int64_t first, std::int64_t n, float* h, std::vector<std::uint16_t>& scratch) {
    const float* in = x + first * C;
    if (norm.weight) {
      thread_local std::vector<float> rows;
      rows.resize(static_cast<std::size_t>(n * C));
      layerNormRows(in, norm.weight, norm.bias, C, norm.eps, 0, n, nullptr, rows.data());
      in = rows.data();
    }
    productRows(in, C, n, p1, b1, h, hidden, false, scratch);
    geluRows(h, n * hidden);
    productRows(h, hidden, n, p2, b2, out + first * cout, cout, accumulate, scratch);
  });
  throwIfProductFailed();
}

void octreeConv(const float* x, std::int64_t N, std::int64_t C, const std::int32_t* idx, std::int64_t rows,
                std::int64_t kdim, const ProductWeights& w, const float* bias, float* out) {
  if (w.transposed || w.K != kdim * C) throw InvalidInputError("octreeConv: (k*Cin, Cout) weights expected");
  const std::int64_t K = w.K, cout = w.N;
  // Each block's rows are gathered into the per-thread buffer, then multiplied at once.
  forRowBlocks(rows, K, [&](std::int64_t first, std::int64_t n, float* g, std::vector<std::uint16_t>& scratch) {
    for (std::int64_t r = 0; r < n; ++r)
      for (std::int64_t k = 0; k < kdim; ++k) {
        const std::int64_t src = idx[(first + r) * kdim + k];
        float* dst = g + r * K + k * C;
        if (src >= 0 && src < N)
          std::memcpy(dst, x + src * C, static_cast<std::size_t>(C) * sizeof(float));
        else
          std::memset(dst, 0, static_cast<std::size_t>(C) * sizeof(float));
      }
    productRows(g, K, n, w, bias, out + first * cout, cout, false, scratch);
  });
  throwIfProductFailed();
}

void depthwiseConv(const float* x, std::int64_t N, std::int64_t C, const std::int32_t* neighbours, const float* w,
                   float* out) {
  const std::int64_t block = 256;  // rows per task
#pragma omp parallel for schedule(static) num_threads(threadsFor(N / block))
  for (std::int64_t first = 0; first < N; first += block)
    depthwiseRows(x, neighbours, w, N, C, first, std::min(N, first + block), out);
}

void windowAttention(const float* qkv, std::int64_t W, std::int64_t T, std::int64_t C, int heads, float scale,
                     const RpeBias* rpe, const float* masks, const std::vector<std::int64_t>& mask_of, float* out,
                     float* probs) {
  const std::int64_t H = heads, d = C / H;
  if (rpe && (rpe->heads != H || rpe->rows % 3 != 0))
    throw InvalidInputError("windowAttention: the RPE table does not fit the heads or the layout");
  // Windows are independent: split over the threads, each with its own scratch.
#pragma omp parallel num_threads(threadsFor(W))
  {
    std::vector<float> kt(static_cast<std::size_t>(H * d * T)), v(static_cast<std::size_t>(H * T * d)),
        s(static_cast<std::size_t>(T));
    std::vector<float> bias(rpe ? static_cast<std::size_t>(T * H) : 0);
#pragma omp for schedule(static)
    for (std::int64_t w = 0; w < W; ++w) {
      const float* win = qkv + w * T * 3 * C;
      // Keys transposed and values per head: the score loop runs along j, the output loop along channels.
      for (std::int64_t j = 0; j < T; ++j)
        for (std::int64_t h = 0; h < H; ++h)
          for (std::int64_t c = 0; c < d; ++c) {
            kt[static_cast<std::size_t>((h * d + c) * T + j)] = win[j * 3 * C + C + h * d + c];
            v[static_cast<std::size_t>((h * T + j) * d + c)] = win[j * 3 * C + 2 * C + h * d + c];
          }
      const std::int64_t mrow = mask_of.empty() ? -1 : mask_of[static_cast<std::size_t>(w)];
      const std::int64_t* xyz = rpe ? rpe->xyz + w * T * 3 : nullptr;
      for (std::int64_t i = 0; i < T; ++i) {
        if (rpe) rpeBiasRow(rpe->table, rpe->rows / 3, rpe->bound, rpe->relay, xyz, i, T, H, bias.data());
        attendRow(win + i * 3 * C, kt.data(), v.data(), H, T, d, scale, rpe ? bias.data() : nullptr,
                  mrow < 0 ? nullptr : masks + (mrow * T + i) * T, s.data(), out + (w * T + i) * C,
                  probs ? probs + (w * H * T + i) * T : nullptr);
      }
    }
  }
}

}  // namespace model
}  // namespace pcl_hfl
