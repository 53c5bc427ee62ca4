// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file window_partition.h Window structure of one octree depth for the attention layers (spec §3.2, §3.5).
 *
 * Windows are K consecutive tokens of the batch-concatenated sequence, zero-padded to a multiple of K*dilation
 * (the model-level dilation, 4, even where a block does not dilate). Padding tokens carry batch id B.
 */
#include <cstdint>
#include <vector>

#include <pcl_hfl/octree/octree.h>

namespace pcl_hfl {

struct WindowPartition {
  int depth = 0;
  int patch_size = 0;      ///< K
  int block = 0;           ///< K * dilation: padding granularity
  int batch_size = 0;      ///< B
  std::int64_t num_tokens = 0;   ///< N_d, real octants
  std::int64_t num_padded = 0;   ///< N_a = ceil(N_d / block) * block
  std::int64_t num_windows = 0;  ///< N_a / K
  /** Batch id per padded token (N_a); padding = B. */
  std::vector<std::int32_t> token_batch_id;
  /** Per window: batch id of its first token (= minimum id in the window; B for a pure-padding window).
   *  This is ocnn/HFL's `rt_batch_idx` and the relay-token owner m_w. */
  std::vector<std::int64_t> rt_batch_idx;
  /** Windows per cloud; pure-padding windows count for the last cloud (`batch_num_windows`). */
  std::vector<std::int32_t> batch_num_windows;
  /** ADaPE statistics per window, 9 each: mean (3) then upper-triangular unbiased covariance (6) of the
   *  octant-corner coordinates xyz*2^(1-d)-1 of the tokens owned by the window's cloud (`window_stats`). */
  std::vector<float> window_stats;
};

/** \throws InvalidInputError if depth is not in the octree or K, dilation < 1. */
WindowPartition computeWindowPartition(const Octree& octree, int depth, int patch_size, int dilation);

}  // namespace pcl_hfl
