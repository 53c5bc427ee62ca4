// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/octree/window_partition.h>

#include <cmath>
#include <string>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {

WindowPartition computeWindowPartition(const Octree& octree, int depth, int patch_size, int dilation) {
  if (patch_size < 1 || dilation < 1)
    throw InvalidInputError("window partition needs patch_size >= 1 and dilation >= 1");
  const OctreeLevel& lv = octree.getLevel(depth);
  WindowPartition wp;
  wp.depth = depth;
  wp.patch_size = patch_size;
  wp.block = patch_size * dilation;
  wp.batch_size = octree.getBatchSize();
  wp.num_tokens = static_cast<std::int64_t>(lv.size());
  wp.num_padded = (wp.num_tokens + wp.block - 1) / wp.block * wp.block;
  wp.num_windows = wp.num_padded / patch_size;

  const std::int32_t B = wp.batch_size;
  wp.token_batch_id.assign(static_cast<std::size_t>(wp.num_padded), B);
  std::copy(lv.batch_id.begin(), lv.batch_id.end(), wp.token_batch_id.begin());

  wp.rt_batch_idx.resize(static_cast<std::size_t>(wp.num_windows));
  wp.batch_num_windows.assign(static_cast<std::size_t>(B), 0);
  wp.window_stats.assign(static_cast<std::size_t>(wp.num_windows) * 9, 0.0f);
  const double corner_scale = std::ldexp(1.0, 1 - depth);
  for (std::int64_t w = 0; w < wp.num_windows; ++w) {
    const std::int64_t begin = w * patch_size;
    const std::int32_t owner = wp.token_batch_id[static_cast<std::size_t>(begin)];
    wp.rt_batch_idx[static_cast<std::size_t>(w)] = owner;
    ++wp.batch_num_windows[static_cast<std::size_t>(owner < B ? owner : B - 1)];

    // ADaPE statistics over the tokens of the owning cloud. Padding rows have p = 0; a pure-padding window's
    // stats are therefore 0, as in the official code.
    double sum[3] = {0, 0, 0};
    int n = 0;
    const std::int64_t end = std::min<std::int64_t>(begin + patch_size, wp.num_tokens);
    for (std::int64_t t = begin; t < end; ++t) {
      if (lv.batch_id[static_cast<std::size_t>(t)] != owner) continue;
      for (int a = 0; a < 3; ++a) sum[a] += lv.xyz[3 * static_cast<std::size_t>(t) + a] * corner_scale - 1.0;
      ++n;
    }
    if (n == 0) continue;
    double mean[3];
    for (int a = 0; a < 3; ++a) mean[a] = sum[a] / n;
    double cov[6] = {0, 0, 0, 0, 0, 0};
    if (n >= 2) {
      for (std::int64_t t = begin; t < end; ++t) {
        if (lv.batch_id[static_cast<std::size_t>(t)] != owner) continue;
        double c[3];
        for (int a = 0; a < 3; ++a) c[a] = lv.xyz[3 * static_cast<std::size_t>(t) + a] * corner_scale - 1.0 - mean[a];
        cov[0] += c[0] * c[0]; cov[1] += c[0] * c[1]; cov[2] += c[0] * c[2];
        cov[3] += c[1] * c[1]; cov[4] += c[1] * c[2]; cov[5] += c[2] * c[2];
      }
      for (double& v : cov) v /= (n - 1);
    }
    float* out = &wp.window_stats[static_cast<std::size_t>(w) * 9];
    for (int a = 0; a < 3; ++a) out[a] = static_cast<float>(mean[a]);
    for (int k = 0; k < 6; ++k) out[3 + k] = static_cast<float>(cov[k]);
  }
  return wp;
}

}  // namespace pcl_hfl
