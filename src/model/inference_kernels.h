// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file inference_kernels.h The CPU kernels of the inference forward (no autograd, no LibTorch): matrix products
 *  over oneDNN, LayerNorm, GELU MLPs, octree and depth-wise convolutions and windowed attention on raw float rows.
 *
 * Plain loops over row-major float rows, compiled for AVX-512, AVX2 and baseline x86-64 and picked at run time
 * (target_clones), so no -march flag is needed. Rows are split over kernelThreads() (inference_threads.h) in one
 * libgomp team; a kernel called inside a parallel region runs on the calling thread.
 */
#include <cstdint>
#include <vector>

// One clone per instruction set, chosen by the loader (ifunc) on first call (also the training's CPU kernels).
#define PCL_HFL_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))

namespace pcl_hfl {
namespace model {

/** The right-hand side of a product: (K, N) row-major or, \p transposed, (N, K) row-major (a Linear's weight),
 *  float32 or bf16 (uint16 bit patterns). */
struct ProductWeights {
  const void* data = nullptr;
  bool bf16 = false;
  bool transposed = false;
  std::int64_t K = 0, N = 0;
};

/** float32 -> bf16 bit patterns, rounding to nearest even (LibTorch's conversion; NaN stays NaN). */
void toBf16(const float* src, std::int64_t n, std::uint16_t* dst);

/** out (M, N) = x (M, K) @ w + bias, or with \p accumulate out += that. oneDNN's sgemm (gemm_bf16bf16f32 for bf16
 *  weights, the rows rounded to bf16 and float32 accumulation), the rows split over the threads with one
 *  single-threaded product per thread: independent of OpenBLAS (OPENBLAS_CORETYPE), and 1.6-2x OpenBLAS's own two
 *  threads for the network's shapes (docs/benchmarks.md). \p bias (N) or nullptr. \p ldx, \p ldo: row strides.
 *  \throws ModelError if a oneDNN product fails. */
void linearInto(const float* x, std::int64_t ldx, std::int64_t M, const ProductWeights& w, const float* bias,
                float* out, std::int64_t ldo, bool accumulate = false);

/** c (M, N) = op(a) @ op(b), or with \p accumulate c += that, float32 results: oneDNN's sgemm or, with \p bf16, both
 *  operands rounded to bf16 with float32 accumulation (gemm_bf16bf16f32; the same float32 product over the rounded
 *  operands where oneDNN has no bf16 product, PCL_HFL_BF16_EMULATION). The training's products (gather.h). op(a)
 *  is a (M, K) row-major or, with \p transa, the transpose of a (K, M) row-major; op(b) likewise of (K, N) or
 *  (N, K). \p lda, \p ldb, \p ldc: row strides of the stored matrices. One call on the calling thread's oneDNN
 *  threads. \throws ModelError if the product fails. */
void gemm(bool transa, bool transb, std::int64_t M, std::int64_t N, std::int64_t K, const float* a, std::int64_t lda,
          const float* b, std::int64_t ldb, float* c, std::int64_t ldc, bool accumulate, bool bf16);

/** out = alpha * a (M, K) @ b^T (b: (N, K) row-major), float32, rows split over the threads (attention pooling). */
void productTransposed(const float* a, std::int64_t M, std::int64_t K, const float* b, std::int64_t N, float alpha,
                       float* out);
/** out (M, N) = a (M, K) @ b (K, N), float32, rows split over the threads. */
void product(const float* a, std::int64_t M, std::int64_t K, const float* b, std::int64_t N, float* out);

/** LayerNorm over rows of width C: (x - mean) / sqrt(var + eps) * weight + bias (the biased variance, as
 *  nn.LayerNorm), rows over the threads; with \p skip (rows x C) skip + that in the same pass. \p out may be x. */
void layerNorm(const float* x, std::int64_t rows, std::int64_t C, const float* weight, const float* bias, float eps,
               const float* skip, float* out);

/** GELU(x) = x/2 (1 + erf(x / sqrt 2)) in place (nn.GELU's exact form). */
void gelu(float* x, std::int64_t n);

/** A LayerNorm applied to each input row where it is used (weight nullptr: none). */
struct RowNorm {
  const float* weight = nullptr;
  const float* bias = nullptr;
  float eps = 1e-5f;
};

/** out = fc2(GELU(fc1(x))), or with \p accumulate out += that, into contiguous (M, Cout) rows \p out (which may be
 *  \p x itself): blocks of rows over the threads, each block's hidden activations kept in a per-thread buffer
 *  between the two products. With \p norm the rows of x are layer-normalized block by block on the way in (no
 *  normalized copy of x). \param x (M, w1.K) contiguous. */
void mlpInto(const float* x, std::int64_t M, const ProductWeights& w1, const float* b1, const ProductWeights& w2,
             const float* b2, float* out, bool accumulate, const RowNorm& norm = {});

/** ocnn's octree convolution: out[n] = sum_k x[idx[n, k]] @ w[k] (+ bias), rows gathered block by block into
 *  per-thread buffers (no padded copy of \p x, no whole-layer gather) and multiplied as linearInto does.
 *  \param x (N, C), \param idx (rows, kdim) where a value outside [0, N) means "missing" (zeros),
 *  \param w (kdim*C, Cout) not transposed, \param bias (Cout) or nullptr, \param out (rows, Cout). */
void octreeConv(const float* x, std::int64_t N, std::int64_t C, const std::int32_t* idx, std::int64_t rows,
                std::int64_t kdim, const ProductWeights& w, const float* bias, float* out);

/** Depth-wise 3x3x3 octree convolution: out[n] = sum_k w[k] * x[idx[n, k]] (rows, channel-wise product).
 *  \param x (N, C), \param neighbours (N, 27) where a value outside [0, N) means "missing", \param w (27, C). */
void depthwiseConv(const float* x, std::int64_t N, std::int64_t C, const std::int32_t* neighbours, const float* w,
                   float* out);

/** Relative position bias of a window layout, as the kernel reads it: the three per-axis tables stacked, every
 *  row holding all heads' entries side by side. */
struct RpeBias {
  const float* table = nullptr;       ///< (3R, H): the official rpe_table, table[a*R + clamp(d_a) + bound, h]
  std::int64_t heads = 0;             ///< H
  const std::int64_t* xyz = nullptr;  ///< (windows, T, 3) coordinates of the window tokens (row-major)
  std::int64_t rows = 0;              ///< 3R
  std::int64_t bound = 0;
  bool relay = false;                 ///< token 0 of each window is a relay token (bias 0 in its row and column)
};

/** Windowed multi-head attention of W windows: per window and head, softmax((scale * q) k^T + rpe + mask) v, the
 *  official order of OctreeAttention, in one pass that reads q, k, v from \p qkv (W, T, 3C) in the official
 *  (T, 3, H, C/H) layout and writes \p out (W, T, C) with heads side by side.
 *  \param rpe nullptr for no bias. \param masks (count, T, T) 0 / -1000 id masks; \param mask_of window w's row in
 *  \p masks or -1 (empty vector: none). \param probs nullptr, or (W, H, T, T) for the softmax probabilities (what
 *  the training's backward needs). */
void windowAttention(const float* qkv, std::int64_t W, std::int64_t T, std::int64_t C, int heads, float scale,
                     const RpeBias* rpe, const float* masks, const std::vector<std::int64_t>& mask_of, float* out,
                     float* probs = nullptr);

}  // namespace model
}  // namespace pcl_hfl
