// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file octree_context.h Everything the network needs from an octree, as plain arrays, computed once per forward
 *  pass (the role of the official OctreeT; the training library views them as tensors, training/tensor_context.h): gather tables for the convolutions and the window layouts of the attention
 *  layers with their RPE indices and masks (spec §3.2, §3.5–3.7, §3.9).
 *
 * Work that only ever produces masked-out values is not represented: windows made purely of padding tokens are
 * dropped (their relay tokens are masked from every real token, spec §3.11), while window boundaries stay where the
 * official padding puts them (multiples of K, dilated blocks of K*dilation from the batch start).
 */
#include <map>
#include <vector>

#include <cstdint>
#include <pcl_hfl/model/model_config.h>
#include <pcl_hfl/octree/octree.h>

namespace pcl_hfl {
namespace model {

/** Additive mask value between tokens of different clouds (official: -1000, not -inf). */
constexpr float kMaskValue = -1000.0f;

/** Convolution gather tables of one depth. Missing entries point at row N (a zero row appended by the conv). */
struct DepthTables {
  int depth = 0;
  std::int64_t size = 0;
  std::vector<std::int32_t> neighbours;  ///< (N, 27) (row N = missing: an appended zero row)
  std::vector<std::int32_t> children;    ///< (N, 8) into depth+1 rows (row N_{d+1} = empty); empty at the leaf depth
  std::vector<std::int64_t> batch_count;
};

/** Windows of one depth for one attention flavour. Window w, position p holds padded-sequence token tok(w,p). */
struct WindowLayout {
  std::int64_t num_tokens = 0;   ///< N (real tokens)
  std::int64_t num_windows = 0;  ///< windows actually computed
  std::int64_t patch = 0;        ///< K
  std::int64_t dilation = 1;
  std::int64_t length = 0;       ///< tokens per window: K, or K+1 with the relay token in front
  std::int64_t num_padded = 0;   ///< rows after zero-padding the sequence (num_windows * K)
  bool relay = false;            ///< relay token prepended (H-OSA)
  std::int64_t rpe_rows = 0;     ///< 3R: rows of the RPE table; index 3R selects an appended zero row
  std::int64_t rpe_bound = 0;    ///< relative offsets are clamped to [-bound, bound]; R = 2 * bound + 1
  /** (num_windows, length, 3) int64 coordinates of each window's tokens (0 for padding and the relay slot). The
   *  RPE indices (length^2 * 3 per window) are derived from them per chunk of windows, not stored. */
  std::vector<std::int64_t> rpe_xyz;
  std::vector<std::int64_t> leaky;  ///< (nL): windows holding tokens of different ids, ascending
  std::vector<float> leaky_mask;    ///< (nL, 1, length, length): 0 / kMaskValue
};

/** A pyramid level: its H-OSA windows plus what relay-token initialisation needs. */
struct LevelLayout {
  int depth = 0;
  WindowLayout windows;          ///< non-dilated, relay token in front
  std::vector<float> pool_weights;  ///< (num_windows, 1, K): 1/n for tokens of the window's owner cloud, else 0
  std::vector<float> adape_stats;   ///< (num_windows, 9); empty without ADaPE
  std::vector<std::int64_t> owner;  ///< cloud of each window (its first token)
};

/** RTSA sequences: per cloud, its relay tokens of all levels in level order, zero-padded to L. */
struct RtsaLayout {
  std::int64_t length = 0;       ///< L
  std::vector<std::int64_t> gather;   ///< (B*L) into cat(level RTs) plus one zero row at the end
  std::vector<std::int64_t> scatter;  ///< (total RTs): position of each RT in the (B*L) sequence
  std::vector<float> mask;            ///< (B, 1, L, L), or empty when no padding exists
};

/** Per-cloud padding of one level for attention pooling. */
struct PoolLayout {
  std::int64_t length = 0;       ///< N_max
  std::vector<std::int64_t> gather;  ///< (B*N_max) into the level rows plus one zero row
  std::vector<float> mask;           ///< (B, 1, N_max), or empty when all clouds have N_max tokens
};

struct OctreeContext {
  int batch_size = 0;
  int depth = 0;
  std::vector<float> input_feature;        ///< (N_D, 3)
  std::map<int, DepthTables> tables;       ///< depths D .. coarsest pyramid depth
  std::map<int, WindowLayout> octf_windows;  ///< OctFormer stage layouts, keyed by dilation
  std::vector<LevelLayout> levels;
  RtsaLayout rtsa;
  std::vector<PoolLayout> pool;
};

/** \throws InvalidInputError if the octree depth differs from the config's or a level is missing. */
OctreeContext buildOctreeContext(const Octree& octree, const ModelConfig& cfg);

}  // namespace model
}  // namespace pcl_hfl
