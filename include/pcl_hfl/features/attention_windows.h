// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file attention_windows.h Which attention window each point of a cloud falls in, at every attention depth of
 *  the model (the paper's supplementary figures colour points this way), and the pictures of it. */
#include <cstdint>
#include <string>
#include <vector>

#include <pcl_hfl/features/descriptor_pipeline.h>

namespace pcl_hfl {

/** The windows of one attention depth: K consecutive octants of the (single-cloud) token sequence, or, dilated,
 *  every dilation-th octant of a block of K * dilation (spec §3.2). */
struct AttentionWindowLevel {
  int depth = 0;
  int dilation = 1;
  std::vector<std::int64_t> window;  ///< per point of AttentionWindows::points
};

struct AttentionWindows {
  PointMatrix points;  ///< the points the octree was built from, back in the input frame (metres for raw clouds)
  /** The OctFormer stage depth without and with the model's dilation, then the pyramid depths, finest first. */
  std::vector<AttentionWindowLevel> levels;
};

/** Windows of one raw cloud under \p pipeline's preprocessing and model (the cloud alone in its batch).
 *  \throws InvalidInputError as DescriptorPipeline::prepare. */
AttentionWindows attentionWindows(const DescriptorPipeline& pipeline, const PointMatrix& raw);

/** Writes `<prefix>.windows_d<depth>[_dil<k>].pcd` (x y z rgb, a colour per window) for every level and
 *  `<prefix>.windows.png`, a bird's-eye panel per level. Returns the files written. Atomic. \throws IOError. */
std::vector<std::string> writeAttentionWindows(const std::string& prefix, const AttentionWindows& windows);

}  // namespace pcl_hfl
