// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file tensor_context.h The octree context (model/octree_context.h) as LibTorch tensors, for the autograd network
 *  of training (training/network.h): the same layouts, field for field. */
#include <map>
#include <vector>

#include <ATen/ATen.h>

#include "model/octree_context.h"

namespace pcl_hfl {
namespace model {

struct TensorDepthTables {
  int depth = 0;
  std::int64_t size = 0;
  at::Tensor neighbours;    ///< (N, 27) int32 (row N = missing: an appended zero row)
  at::Tensor neighbours_t;  ///< (27, N) int32: the same, slot-major, for the depth-wise conv
  at::Tensor children;      ///< (N, 8) int32 into depth+1 rows; undefined at the leaf depth
  std::vector<std::int64_t> batch_count;
};

struct TensorWindowLayout {
  std::int64_t num_tokens = 0, num_windows = 0, patch = 0, dilation = 1, length = 0, num_padded = 0;
  bool relay = false;
  std::int64_t rpe_rows = 0, rpe_bound = 0;
  at::Tensor rpe_xyz;                    ///< (num_windows, length, 3) int64
  at::Tensor leaky;                      ///< (nL) int64
  std::vector<std::int64_t> leaky_list;  ///< the same on the host, for chunking
  at::Tensor leaky_mask;                 ///< (nL, 1, length, length) float
};

struct TensorLevelLayout {
  int depth = 0;
  TensorWindowLayout windows;
  at::Tensor pool_weights;  ///< (num_windows, 1, K)
  at::Tensor adape_stats;   ///< (num_windows, 9), undefined without ADaPE
  std::vector<std::int64_t> owner;
};

struct TensorRtsaLayout {
  std::int64_t length = 0;
  at::Tensor gather, scatter;  ///< int64
  at::Tensor mask;             ///< (B, 1, L, L) or undefined
};

struct TensorPoolLayout {
  std::int64_t length = 0;
  at::Tensor gather;  ///< int64
  at::Tensor mask;    ///< (B, 1, N_max) or undefined
};

struct TensorContext {
  int batch_size = 0;
  int depth = 0;
  at::Tensor input_feature;
  std::map<int, TensorDepthTables> tables;
  std::map<int, TensorWindowLayout> octf_windows;
  std::vector<TensorLevelLayout> levels;
  TensorRtsaLayout rtsa;
  std::vector<TensorPoolLayout> pool;
};

/** The tensors of \p ctx (copies of its arrays). */
TensorContext toTensorContext(const OctreeContext& ctx);
/** toTensorContext(buildOctreeContext(octree, cfg)). \throws as buildOctreeContext. */
TensorContext buildTensorContext(const Octree& octree, const ModelConfig& cfg);

}  // namespace model
}  // namespace pcl_hfl
