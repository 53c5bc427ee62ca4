// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/model/model_cost.h>

#include <algorithm>
#include <chrono>
#include <vector>

#include <random>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/octree/window_partition.h>

#include "model/inference_kernels.h"
#include "model/inference_threads.h"

namespace pcl_hfl {

namespace {

double convFlop(std::int64_t rows, int kernel, int cin, int cout) { return 2.0 * rows * kernel * cin * cout; }

/** One transformer block over tokens grouped in windows of `window` tokens (num_windows of them) plus `mlp_rows`
 *  rows through the 4C MLP: qkv + proj on every windowed token (padding included, as the official code pads before
 *  the projections) and attention in every window. */
void addBlock(ModelCost& c, double windowed_rows, double num_windows, double window, double mlp_rows, int C) {
  c.linear_gflop += 2.0 * windowed_rows * C * (3.0 * C + C) * 1e-9;
  c.linear_gflop += 2.0 * mlp_rows * C * (4.0 * C) * 2.0 * 1e-9;
  c.attention_gflop += 2.0 * 2.0 * num_windows * window * window * C * 1e-9;
}

}  // namespace

ModelCost estimateModelCost(const ModelConfig& cfg, const Octree& octree) {
  if (octree.getDepth() != cfg.octree_depth)
    throw InvalidInputError("octree depth " + std::to_string(octree.getDepth()) + " differs from the model's " +
                            std::to_string(cfg.octree_depth));
  ModelCost c;
  const int D = cfg.octree_depth;
  const int C0 = cfg.channels[0], C1 = cfg.channels.back();
  const int K = cfg.patch_size;
  const auto n = [&](int d) { return static_cast<double>(octree.getLevel(d).size()); };
  // stem: CNR(3->C/4) at D, down to D-1 (C/2), CNR at D-1, down to D-2 (C), CNR proj at D-2
  c.conv_gflop += (convFlop(octree.getLevel(D).size(), 27, 3, C0 / 4) + convFlop(octree.getLevel(D - 1).size(), 8, C0 / 4, C0 / 2) +
                   convFlop(octree.getLevel(D - 1).size(), 27, C0 / 2, C0 / 2) +
                   convFlop(octree.getLevel(D - 2).size(), 8, C0 / 2, C0) +
                   convFlop(octree.getLevel(D - 2).size(), 27, C0, C0)) * 1e-9;
  const int ds = cfg.getStageDepth();
  const WindowPartition stage = computeWindowPartition(octree, ds, K, cfg.dilation);
  for (int b = 0; b < cfg.num_blocks[0]; ++b) {
    c.conv_gflop += 2.0 * n(ds) * 27 * C0 * 1e-9;  // depth-wise CPE
    addBlock(c, static_cast<double>(stage.num_padded), static_cast<double>(stage.num_windows), K, n(ds), C0);
  }
  c.conv_gflop += convFlop(octree.getLevel(ds - 1).size(), 8, C0, C1) * 1e-9;
  double rt_tokens = 0;
  std::vector<WindowPartition> levels;
  for (int j = 0; j < cfg.num_pyramid_levels; ++j) {
    levels.push_back(computeWindowPartition(octree, cfg.getPyramidDepth(j), K, cfg.dilation));
    rt_tokens += static_cast<double>(levels.back().num_windows);
    if (j + 1 < cfg.num_pyramid_levels) c.conv_gflop += convFlop(octree.getLevel(cfg.getPyramidDepth(j + 1)).size(), 8, C1, C1) * 1e-9;
  }
  const int iterations = cfg.num_blocks.back();
  for (int i = 0; i < iterations; ++i) {
    // RTSA over each cloud's relay tokens (the longest cloud bounds the padded sequence length)
    const double B = octree.getBatchSize();
    const double L = rt_tokens / B;  // average per cloud; exact for B = 1
    addBlock(c, B * L, B, L, B * L, C1);
    for (const auto& wp : levels) {
      c.conv_gflop += 2.0 * wp.num_tokens * 27 * C1 * 1e-9;
      // H-OSA runs the whole block on the windowed (padded) sequence with each window's relay token prepended
      const double windowed = static_cast<double>(wp.num_windows) * (K + 1);
      addBlock(c, windowed, static_cast<double>(wp.num_windows), K + 1.0, windowed, C1);
    }
  }
  // attention pooling (learned queries over each level's tokens) and the mixer
  double pooled = 0;
  for (int j = 0; j < cfg.num_pyramid_levels; ++j) {
    pooled += cfg.k_pooled_tokens[static_cast<std::size_t>(j)];
    c.attention_gflop += 2.0 * 2.0 * cfg.k_pooled_tokens[static_cast<std::size_t>(j)] * levels[static_cast<std::size_t>(j)].num_tokens * C1 * 1e-9;
  }
  const double B = octree.getBatchSize();
  c.linear_gflop += B * 4 * 2.0 * 2.0 * pooled * C1 * C1 * 1e-9;
  return c;
}

double measureGemmGflops(int n) {
  std::mt19937 engine(1);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<float> a(static_cast<std::size_t>(n) * n), b(a.size()), p(a.size());
  for (auto& v : a) v = u(engine);
  for (auto& v : b) v = u(engine);
  const model::InferenceThreadScope threads;  // the inference forward's products, on its threads
  std::vector<double> rates;
  for (int r = 0; r < 5; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    model::product(a.data(), n, n, b.data(), n, p.data());
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (r > 0) rates.push_back(2.0 * n * n * n / s * 1e-9);
  }
  std::sort(rates.begin(), rates.end());
  return rates[rates.size() / 2];
}

}  // namespace pcl_hfl
