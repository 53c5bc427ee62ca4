// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file model_cost.h Arithmetic cost of one official HOTFormerLoc forward pass on a given octree batch, counted the
 *  way the official code computes it (padding windows included), so that benchmarks can report achieved GFLOP/s. */
#include <pcl_hfl/model/model_config.h>
#include <pcl_hfl/octree/octree.h>

namespace pcl_hfl {

struct ModelCost {
  double linear_gflop = 0;     ///< qkv, proj, MLPs, mixer (multiply-add = 2 FLOP)
  double conv_gflop = 0;       ///< octree convolutions (stem, downsamples, depth-wise CPE)
  double attention_gflop = 0;  ///< q k^T and attn v in windows, RTSA, attention pooling
  double total() const { return linear_gflop + conv_gflop + attention_gflop; }
};

/** \throws InvalidInputError if the octree's depth differs from the config's. */
ModelCost estimateModelCost(const ModelConfig& config, const Octree& octree);

/** Measured float32 matrix-product rate of the inference forward's products (oneDNN, rows over the threads of
 *  pcl_hfl::getNumThreads()), GFLOP/s (median of a few n x n products). */
double measureGemmGflops(int n = 1024);

}  // namespace pcl_hfl
