#pragma once
/** \file inference_kernels.h Fused CPU kernels for the inference forward pass (no autograd): each replaces a chain
 *  of LibTorch element-wise ops that made ~half of the forward's time (one pass over memory instead of 5-54).
 *
 * Plain loops over raw float rows, compiled for AVX-512, AVX2 and baseline x86-64 and picked at run time
 * (target_clones), so no -march flag is needed. The training path keeps the differentiable LibTorch ops; the parity
 * tests hold both to the official fixtures.
 */
#include <cstdint>
#include <vector>

#include <ATen/ATen.h>

namespace pcl_hfl {
namespace model {

/** out = x @ w^T + bias for float32 rows without autograd (Linear's layout: \p w (N, K), \p bias (N) or undefined).
 *  oneDNN's sgemm, the rows split over kernelThreads() with one single-threaded product per thread: independent of
 *  OpenBLAS's kernel choice (OPENBLAS_CORETYPE), in the same libgomp team as the other kernels, and 1.6-2x
 *  OpenBLAS's own two threads for the network's shapes (docs/benchmarks.md). A bf16 \p w (bf16 mode) multiplies
 *  the rows rounded to bf16, accumulating in float32 (oneDNN's gemm_bf16bf16f32).
 *  \param x (M, K) rows with unit column stride. \param out (M, N) rows (may be a narrow of a larger tensor); with
 *  \p accumulate the product and bias are added to what \p out holds. */
void linearInto(const at::Tensor& x, const at::Tensor& w, const at::Tensor& bias, const at::Tensor& out,
                bool accumulate = false);
at::Tensor linear(const at::Tensor& x, const at::Tensor& w, const at::Tensor& bias);

/** LayerNorm over the last dimension without autograd: (x - mean) / sqrt(var + eps) * weight + bias per row (the
 *  biased variance, as nn.LayerNorm), rows over the threads; with \p skip (x's shape) skip + that, in the same pass. */
at::Tensor layerNorm(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias, double eps,
                     const at::Tensor& skip = {});

/** skip + fc2(GELU(fc1(x))) without autograd: blocks of rows over the threads, each block's hidden activations kept
 *  in a per-thread buffer between the two products (as linearInto; float32 or bf16 weights). \param x (M, C),
 *  \param w1 (hidden, C), \param w2 (Cout, hidden), \param skip (M, Cout) or undefined. */
at::Tensor mlp(const at::Tensor& x, const at::Tensor& w1, const at::Tensor& b1, const at::Tensor& w2,
               const at::Tensor& b2, const at::Tensor& skip);
/** A LayerNorm applied to each input row where it is used (undefined weight: none). */
struct RowNorm {
  at::Tensor weight, bias;
  double eps = 1e-5;
};

/** out = fc2(GELU(fc1(x))), or with \p accumulate out += that, into contiguous (M, Cout) rows \p out (which may be
 *  \p x itself): mlp without a copy of the skip where the caller's rows may take the sum. With \p norm the rows of x
 *  are layer-normalised block by block on the way in (no normalised copy of x). */
void mlpInto(const at::Tensor& x, const at::Tensor& w1, const at::Tensor& b1, const at::Tensor& w2,
             const at::Tensor& b2, const at::Tensor& out, bool accumulate, const RowNorm& norm = {});

/** ocnn's octree convolution without autograd: out[n] = sum_k x[idx[n, k]] @ w[k] (+ bias), rows gathered block by
 *  block into per-thread buffers (no padded copy of \p x, no whole-layer gather) and multiplied as linearInto does.
 *  \param x (N, Cin) float, \param idx (rows, k) int32 where N (or any value outside [0, N)) means "missing" (zeros),
 *  \param w (k*Cin, Cout), \param bias (Cout) or undefined. */
at::Tensor octreeConv(const at::Tensor& x, const at::Tensor& idx, const at::Tensor& w, const at::Tensor& bias);

/** Depth-wise 3x3x3 octree convolution: out[n] = sum_k w[k] * x[idx[n, k]] (rows, channel-wise product).
 *  \param x (N, C) float, \param neighbours (N, 27) int32 where the value N means "missing", \param w (27, C). */
at::Tensor depthwiseConv(const at::Tensor& x, const at::Tensor& neighbours, const at::Tensor& w);

/** Relative position bias of a window layout, as the kernel reads it: the three per-axis tables stacked, every
 *  row holding all heads' entries side by side. */
struct RpeBias {
  at::Tensor table;         ///< (3R, H) float: the official rpe_table, table[a*R + clamp(d_a) + bound, h]
  const std::int64_t* xyz = nullptr;  ///< (windows, T, 3) coordinates of the window tokens (row-major)
  std::int64_t rows = 0;    ///< 3R
  std::int64_t bound = 0;
  bool relay = false;       ///< token 0 of each window is a relay token (bias 0 in its row and column)
};

/** Windowed multi-head attention of W windows without autograd: per window and head,
 *  softmax((scale * q) k^T + rpe + mask) v, the official order of OctreeAttention, in one pass that reads q, k, v
 *  from \p qkv (W, T, 3C) in the official (T, 3, H, C/H) layout and writes (W, T, C) with heads side by side (no
 *  head permutes, no batched small GEMMs: LibTorch runs those as one BLAS call per window and head).
 *  \param rpe nullptr for no bias. \param masks (count, T, T) 0 / -1000 id masks; \param mask_of window w's row in
 *  \p masks or -1 (empty vector: none). */
at::Tensor windowAttention(const at::Tensor& qkv, int heads, float scale, const RpeBias* rpe, const float* masks,
                           const std::vector<std::int64_t>& mask_of);

}  // namespace model
}  // namespace pcl_hfl
