// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file gather.h Differentiable gathers of the training network with a cheap backward on the CPU. LibTorch
 *  1.13's backward of index_select is index_add_, which on the CPU runs one TensorIterator call per gathered row,
 *  and embedding_bag's (the relative position bias) sorts its indices first: together a quarter of a training step
 *  of the compact model. Here the backward is one serial scatter-add loop in index order, the order index_add_
 *  adds in, so gradients are bitwise those of index_select; forwards are the same copies and sums. Other devices
 *  keep LibTorch's ops. */
#include <cstdint>

#include <ATen/ATen.h>

namespace pcl_hfl {
namespace model {

/** Rows \p index (int32 or int64, 1-D) of \p x (N, C); the index N gives a zero row (a missing neighbour), as
 *  gathering from x with one zero row appended. Differentiable in \p x. */
at::Tensor gatherRows(const at::Tensor& x, const at::Tensor& index);

/** \p x with one zero row appended: the target of every "missing" gather index (LibTorch's own ops, any device). */
at::Tensor withZeroRow(const at::Tensor& x);

/** Relative position bias (count, H, T, T) of \p count windows: for tokens i, j the sum over the three axes a of
 *  table[a * (2 * bound + 1) + clamp(xyz[i][a] - xyz[j][a], -bound, bound) + bound], as the official code's
 *  three-row lookup; with \p relay, token 0 of every window (the relay token) gets 0 in its row and column.
 *  \param table (3 * (2 * bound + 1), H) float \param xyz (count, T, 3) int64. Differentiable in \p table. */
/** Octree convolution (ocnn OctreeConv): out = gather(x, idx) viewed as (rows, kdim * Cin) @ weights (+ bias), in
 *  row chunks of \p chunk_rows. The backward gathers each chunk again instead of keeping the gathered rows (kdim
 *  copies of x: at the stem's depths the largest buffers of a step, each a fresh allocation to clear).
 *  \param x (N, Cin) float \param idx (rows, kdim) int32, N = missing \param weights (kdim * Cin, Cout)
 *  \param bias (Cout) or undefined. Differentiable in x, weights and bias. */
at::Tensor octreeConvolution(const at::Tensor& x, const at::Tensor& idx, const at::Tensor& weights,
                             const at::Tensor& bias, std::int64_t chunk_rows);

/** Depth-wise 3x3x3 octree convolution: out[n] = sum_k x[neighbours[n][k]] * weights[k] (the index N: a missing
 *  neighbour), forward by the inference kernel (model/inference_kernels.h); the backward computes both gradients in
 *  one pass over the table, keeping only \p x instead of LibTorch's 27 gathered copies of it.
 *  \param x (N, C) float \param neighbours (N, 27) int32 \param weights (27, C). Differentiable in x and weights. */
at::Tensor depthwiseConvolution(const at::Tensor& x, const at::Tensor& neighbours, const at::Tensor& weights);

at::Tensor relativePositionBias(const at::Tensor& table, const at::Tensor& xyz, std::int64_t bound, bool relay);

}  // namespace model
}  // namespace pcl_hfl
