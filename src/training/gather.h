// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file gather.h The training network's CPU autograd functions with a cheap backward: gathers, convolutions, the
 *  window attention and LayerNorm. LibTorch 1.13's backward of index_select is index_add_, which on the CPU runs one
 *  TensorIterator call per gathered row, and embedding_bag's (the relative position bias) sorts its indices first:
 *  together a quarter of a training step of the compact model. Here the backward is one serial scatter-add loop in
 *  index order, the order index_add_ adds in, so gradients are bitwise those of index_select; forwards are the same
 *  copies and sums. Other devices keep LibTorch's ops. */
#include <cstdint>
#include <vector>

#include <ATen/ATen.h>

namespace pcl_hfl {
namespace model {

/** Rows \p index (int32 or int64, 1-D) of \p x (N, C); the index N gives a zero row (a missing neighbour), as
 *  gathering from x with one zero row appended. Differentiable in \p x. */
at::Tensor gatherRows(const at::Tensor& x, const at::Tensor& index);

/** \p x with one zero row appended: the target of every "missing" gather index (LibTorch's own ops, any device). */
at::Tensor withZeroRow(const at::Tensor& x);

/** Octree convolution (ocnn OctreeConv): out = gather(x, idx) viewed as (rows, kdim * Cin) @ weights (+ bias), in
 *  row chunks of \p chunk_rows. The backward gathers each chunk again instead of keeping the gathered rows (kdim
 *  copies of x: at the stem's depths the largest buffers of a step, each a fresh allocation to clear).
 *  \param x (N, Cin) float \param idx (rows, kdim) int32, N = missing \param weights (kdim * Cin, Cout)
 *  \param bias (Cout) or undefined \param bf16 the three products (forward, dW, dx) over bf16-rounded operands
 *  (float32 accumulation and results, as linearProduct). Differentiable in x, weights and bias. */
at::Tensor octreeConvolution(const at::Tensor& x, const at::Tensor& idx, const at::Tensor& weights,
                             const at::Tensor& bias, std::int64_t chunk_rows, bool bf16 = false);

/** nn.Linear, x (..., in) @ weight^T + bias, its three products (forward, dx, dW) by oneDNN (model::gemm: shapes
 *  of a few dozen columns ran 1.2-2.5x faster than LibTorch's OpenBLAS products here), with \p bf16 over
 *  bf16-rounded operands and float32 results (LibTorch's own bf16 matmul generates a JIT kernel for every new row
 *  count, which cost more than the products). \param bias (out) or undefined. Differentiable in x, weight, bias. */
at::Tensor linearProduct(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias, bool bf16 = false);

/** Depth-wise 3x3x3 octree convolution: out[n] = sum_k x[neighbours[n][k]] * weights[k] (the index N: a missing
 *  neighbour), forward by the inference kernel (model/inference_kernels.h); the backward computes both gradients in
 *  one pass over the table, keeping only \p x instead of LibTorch's 27 gathered copies of it.
 *  \param x (N, C) float \param neighbours (N, 27) int32 \param weights (27, C). Differentiable in x and weights. */
at::Tensor depthwiseConvolution(const at::Tensor& x, const at::Tensor& neighbours, const at::Tensor& weights);

/** skip + LayerNorm(x) over the last dimension (nn.LayerNorm), forward by the inference kernel (layerNorm of
 *  model/inference_kernels.h), the backward one pass over the rows: LibTorch's kernels were ~7 % of a training step
 *  at the compact models' widths (16-32 channels). \param x (..., C) float \param weight, bias (C) \param skip of
 *  x's shape or undefined. Differentiable in x, weight, bias and skip. */
at::Tensor layerNormalization(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias,
                              const at::Tensor& skip, double eps);

/** OctreeAttention's windowed multi-head attention with its relative position bias: per window and head
 *  softmax((scale q) k^T + bias + mask) v, where the bias of tokens i, j is the sum over the three axes a of
 *  table[a * (2 * bound + 1) + clamp(xyz[i][a] - xyz[j][a], -bound, bound) + bound, h] (the official three-row
 *  lookup; with \p relay, 0 in token 0's row and column). The forward is the inference
 *  kernel (windowAttention of model/inference_kernels.h), which also keeps the softmax probabilities; the backward
 *  runs window by window over them, and the bias's gradient goes straight into the table's rows, instead of
 *  LibTorch's batched products, bias lookup and softmax and their backward (a fifth of a training step).
 *  \param qkv (W, T, 3C) float in the official (T, 3, H, C/H) layout \param scale of q (1/sqrt(C/H))
 *  \param table (3 * (2 * bound + 1), heads) \param xyz (W, T, 3) int64 \param relay token 0 of every window is a
 *  relay token \param masks (count, T, T) 0 / -1000 id masks or undefined \param mask_of window w's row of \p masks
 *  or -1 (empty: none). Returns (W, T, C), heads side by side; differentiable in \p qkv and \p table. */
at::Tensor octreeWindowAttention(const at::Tensor& qkv, int heads, double scale, const at::Tensor& table,
                                 const at::Tensor& xyz, std::int64_t bound, bool relay, const at::Tensor& masks,
                                 std::vector<std::int64_t> mask_of);

}  // namespace model
}  // namespace pcl_hfl
