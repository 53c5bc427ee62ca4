// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file octree.h The ocnn-compatible octree of a batch of clouds (spec §2.4–2.6).
 *
 * Octants of every depth are stored non-empty only, in (batch, Morton key) order with x the most significant bit of
 * each triple, exactly as ocnn's `Octree.build_octree` + `merge_octrees` order them, so that rows of the network's
 * feature matrices line up with the official implementation. No LibTorch here: the model converts these arrays.
 */
#include <cstdint>
#include <memory>
#include <vector>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {

/** Non-empty octants of one depth across the whole batch. */
struct OctreeLevel {
  int depth = 0;
  /** (batch << 48) | Morton key, strictly ascending. */
  std::vector<std::uint64_t> keys;
  /** Integer octant coordinates at this depth, 3 per octant (x, y, z), each in [0, 2^depth). */
  std::vector<std::int32_t> xyz;
  /** Cloud index of each octant. */
  std::vector<std::int32_t> batch_id;
  /** Number of octants of each cloud (ocnn's `batch_nnum_nempty`). */
  std::vector<std::int32_t> batch_count;
  /** Row of the parent octant at depth-1 (empty at depth 0). */
  std::vector<std::int32_t> parent;
  /** 8 per octant: row of child slot 4bx+2by+bz at depth+1, or -1 when that child is empty (empty at the leaf depth).
   *  This is ocnn's stride-2 '222' table seen from the parent. */
  std::vector<std::int32_t> children;
  /** 27 per octant: row of the non-empty neighbour in slot (dx+1)*9+(dy+1)*3+(dz+1), or -1 (ocnn '333', nempty). */
  std::vector<std::int32_t> neighbours;

  std::size_t size() const { return keys.size(); }
};

/** Octree of a batch of clouds already in the octree frame ([-1,1]^3 after preprocessing). */
class Octree {
 public:
  using Ptr = std::shared_ptr<Octree>;
  using ConstPtr = std::shared_ptr<const Octree>;

  static constexpr int kMinDepth = 2;
  static constexpr int kMaxDepth = 16;
  /** Depths below this are dense grids (ocnn's full_depth, hard-coded to 2 by the official evaluation). The network
   *  only runs on depths >= 2, so this affects the coarse levels' octant lists, not descriptors. */
  static constexpr int kFullDepth = 2;

  /** \param depth leaf depth D, in [kMinDepth, kMaxDepth]. \throws InvalidInputError otherwise. */
  explicit Octree(int depth);

  /** Build from a batch (one matrix per cloud, in batch order). May be called again: allocations are reused. Coordinates should lie in [-1,1]; +1.0 wraps to
   *  octant 0 exactly as in ocnn. \throws InvalidInputError on an empty batch, an empty cloud or non-finite points. */
  void build(const std::vector<PointMatrix>& clouds);

  int getDepth() const { return depth_; }
  int getBatchSize() const { return batch_size_; }
  /** Depth d in [0, D]. */
  const OctreeLevel& getLevel(int d) const;

  /** For each point of \p cloud (cloud \p batch_index of the batch built, as given to build()): the row at depth
   *  \p depth of the octant that holds it, e.g. to colour points by the attention window of their octant.
   *  \throws InvalidInputError for a depth or batch index out of range, or a point that is in no octant. */
  std::vector<std::int32_t> pointRows(const PointMatrix& cloud, int depth, int batch_index = 0) const;

  /** The 3-channel input feature 'P' (spec §2.6): leaf average mapped back to [-1,1], N_D x 3 row-major. */
  const std::vector<float>& getInputFeatureP() const { return feature_p_; }

 private:
  int depth_;
  int batch_size_ = 0;
  std::vector<OctreeLevel> levels_;
  std::vector<float> feature_p_;
};

}  // namespace pcl_hfl
