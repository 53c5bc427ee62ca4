#pragma once
/** \file octree_context.h Everything the network needs from an octree, as tensors, computed once per forward pass
 *  (the role of the official OctreeT): gather tables for the convolutions and the window layouts of the attention
 *  layers with their RPE indices and masks (spec §3.2, §3.5–3.7, §3.9).
 *
 * Work that only ever produces masked-out values is not represented: windows made purely of padding tokens are
 * dropped (their relay tokens are masked from every real token, spec §3.11), while window boundaries stay where the
 * official padding puts them (multiples of K, dilated blocks of K*dilation from the batch start).
 */
#include <map>
#include <vector>

#include <ATen/ATen.h>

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
  at::Tensor neighbours;  ///< (N, 27) int32 (row N = missing: an appended zero row)
  at::Tensor neighbours_t;  ///< (27, N) int32: the same, slot-major, for the depth-wise conv
  at::Tensor children;    ///< (N, 8) int32 into depth+1 rows (row N_{d+1} = empty); undefined at the leaf depth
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
  at::Tensor rpe_xyz;
  at::Tensor leaky;              ///< (nL) int64: windows holding tokens of different ids, ascending
  std::vector<std::int64_t> leaky_list;  ///< the same on the host, for chunking
  at::Tensor leaky_mask;         ///< (nL, 1, length, length) float, 0 / kMaskValue
};

/** A pyramid level: its H-OSA windows plus what relay-token initialisation needs. */
struct LevelLayout {
  int depth = 0;
  WindowLayout windows;          ///< non-dilated, relay token in front
  at::Tensor pool_weights;       ///< (num_windows, 1, K): 1/n for tokens of the window's owner cloud, else 0
  at::Tensor adape_stats;        ///< (num_windows, 9)
  std::vector<std::int64_t> owner;  ///< cloud of each window (its first token)
};

/** RTSA sequences: per cloud, its relay tokens of all levels in level order, zero-padded to L. */
struct RtsaLayout {
  std::int64_t length = 0;       ///< L
  at::Tensor gather;             ///< (B*L) int64 into cat(level RTs) plus one zero row at the end
  at::Tensor scatter;            ///< (total RTs) int64: position of each RT in the (B*L) sequence
  at::Tensor mask;               ///< (B, 1, L, L) or undefined when no padding exists
};

/** Per-cloud padding of one level for attention pooling. */
struct PoolLayout {
  std::int64_t length = 0;       ///< N_max
  at::Tensor gather;             ///< (B*N_max) int64 into the level rows plus one zero row
  at::Tensor mask;               ///< (B, 1, N_max) or undefined when all clouds have N_max tokens
};

struct OctreeContext {
  int batch_size = 0;
  int depth = 0;
  at::Tensor input_feature;                ///< (N_D, 3)
  std::map<int, DepthTables> tables;       ///< depths D .. coarsest pyramid depth
  std::map<int, WindowLayout> octf_windows;  ///< OctFormer stage layouts, keyed by dilation
  std::vector<LevelLayout> levels;
  RtsaLayout rtsa;
  std::vector<PoolLayout> pool;
};

/** RPE clamp bound of the official code: int(0.8 * K * sqrt(dilation)). */
int rpeBound(int patch_size, int dilation);

/** \throws InvalidInputError if the octree depth differs from the config's or a level is missing. */
OctreeContext buildOctreeContext(const Octree& octree, const ModelConfig& cfg);

}  // namespace model
}  // namespace pcl_hfl
