// SPDX-License-Identifier: BSD-3-Clause
#include "model/octree_context.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/octree/window_partition.h>

#include "model/network_structure.h"

namespace pcl_hfl {
namespace model {
namespace {

/** -1 for "missing" -> row \p missing (an appended zero row in the convolutions). int32 halves the largest arrays of
 *  the context: 27 entries per octant at every depth. */
std::vector<std::int32_t> gatherTable(const std::vector<std::int32_t>& table, std::int64_t missing) {
  std::vector<std::int32_t> t(table.size());
  std::transform(table.begin(), table.end(), t.begin(),
                 [missing](std::int32_t v) { return v < 0 ? static_cast<std::int32_t>(missing) : v; });
  return t;
}

WindowLayout buildWindows(const OctreeLevel& lv, int batch_size, int patch, int dilation, bool relay) {
  WindowLayout wl;
  const std::int64_t N = static_cast<std::int64_t>(lv.size());
  const std::int64_t K = patch, dil = dilation;
  wl.num_tokens = N;
  wl.patch = K;
  wl.dilation = dil;
  wl.relay = relay;
  if (dil == 1) {
    wl.num_windows = (N + K - 1) / K;
  } else {
    // Dilated windows interleave a whole block of K*dil tokens, so every window of the last block is computed.
    wl.num_windows = (N + K * dil - 1) / (K * dil) * dil;
  }
  wl.num_padded = wl.num_windows * K;
  const std::int64_t T = K + (relay ? 1 : 0);
  wl.length = T;
  const std::int64_t bnd = rpeBound(patch, dilation), R = 2 * bnd + 1;
  wl.rpe_rows = 3 * R;
  wl.rpe_bound = bnd;

  std::vector<std::int64_t> window_xyz(static_cast<std::size_t>(wl.num_windows * T * 3), 0);
  std::vector<std::int64_t> leaky;
  std::vector<float> masks;
  std::vector<std::int32_t> ids(T);
  const std::int64_t off = relay ? 1 : 0;
  for (std::int64_t w = 0; w < wl.num_windows; ++w) {
    for (std::int64_t p = 0; p < K; ++p) {
      const std::int64_t t = dil == 1 ? w * K + p : (w / dil) * K * dil + p * dil + w % dil;
      const bool real = t < N;
      ids[off + p] = real ? lv.batch_id[t] : batch_size;
      if (real)
        for (int a = 0; a < 3; ++a) window_xyz[(w * T + off + p) * 3 + a] = lv.xyz[3 * t + a];
    }
    // The relay token belongs to the cloud of the window's first token (= the minimum id in the window).
    if (relay) ids[0] = ids[1];
    bool is_leaky = false;
    for (std::int64_t i = 0; i < T; ++i) is_leaky = is_leaky || ids[i] != ids[0];
    if (is_leaky) {
      leaky.push_back(w);
      for (std::int64_t i = 0; i < T; ++i)
        for (std::int64_t j = 0; j < T; ++j) masks.push_back(ids[i] == ids[j] ? 0.0f : kMaskValue);
    }
  }
  wl.rpe_xyz = std::move(window_xyz);
  wl.leaky = std::move(leaky);
  wl.leaky_mask = std::move(masks);
  return wl;
}

LevelLayout buildLevel(const Octree& octree, const ModelConfig& cfg, int depth) {
  const OctreeLevel& lv = octree.getLevel(depth);
  LevelLayout ll;
  ll.depth = depth;
  ll.windows = buildWindows(lv, octree.getBatchSize(), cfg.patch_size, 1, true);
  const std::int64_t nw = ll.windows.num_windows, K = cfg.patch_size, N = static_cast<std::int64_t>(lv.size());
  std::vector<float> weights(static_cast<std::size_t>(nw * K), 0.0f);
  ll.owner.resize(static_cast<std::size_t>(nw));
  for (std::int64_t w = 0; w < nw; ++w) {
    const std::int32_t owner = lv.batch_id[w * K];
    ll.owner[w] = owner;
    const std::int64_t end = std::min(N, (w + 1) * K);
    std::int64_t n = 0;
    for (std::int64_t t = w * K; t < end; ++t) n += lv.batch_id[t] == owner;
    for (std::int64_t t = w * K; t < end; ++t)
      if (lv.batch_id[t] == owner) weights[t] = 1.0f / static_cast<float>(n);
  }
  ll.pool_weights = std::move(weights);
  if (cfg.useAdape()) {
    const WindowPartition wp = computeWindowPartition(octree, depth, cfg.patch_size, cfg.dilation);
    ll.adape_stats.assign(wp.window_stats.begin(), wp.window_stats.begin() + nw * 9);
  }
  return ll;
}

RtsaLayout buildRtsa(const std::vector<LevelLayout>& levels, int B) {
  std::vector<std::vector<std::int64_t>> rows(static_cast<std::size_t>(B));
  std::int64_t offset = 0;
  for (const auto& lv : levels) {
    for (std::size_t w = 0; w < lv.owner.size(); ++w) rows[lv.owner[w]].push_back(offset + w);
    offset += static_cast<std::int64_t>(lv.owner.size());
  }
  RtsaLayout rl;
  for (const auto& r : rows) rl.length = std::max<std::int64_t>(rl.length, static_cast<std::int64_t>(r.size()));
  const std::int64_t L = rl.length;
  std::vector<std::int64_t> gather(static_cast<std::size_t>(B * L), offset), scatter(static_cast<std::size_t>(offset));
  std::vector<std::int64_t> ids(static_cast<std::size_t>(B * L), 10000);  // the official id of zero-padding
  bool padded = false;
  for (int b = 0; b < B; ++b) {
    padded = padded || static_cast<std::int64_t>(rows[b].size()) < L;
    for (std::size_t p = 0; p < rows[b].size(); ++p) {
      gather[b * L + p] = rows[b][p];
      scatter[rows[b][p]] = b * L + static_cast<std::int64_t>(p);
      ids[b * L + p] = b;
    }
  }
  if (padded) {
    std::vector<float> mask(static_cast<std::size_t>(B * L * L));
    for (int b = 0; b < B; ++b)
      for (std::int64_t i = 0; i < L; ++i)
        for (std::int64_t j = 0; j < L; ++j)
          mask[(b * L + i) * L + j] = ids[b * L + i] == ids[b * L + j] ? 0.0f : kMaskValue;
    rl.mask = std::move(mask);
  }
  rl.gather = std::move(gather);
  rl.scatter = std::move(scatter);
  return rl;
}

PoolLayout buildPool(const OctreeLevel& lv, int B) {
  PoolLayout pl;
  for (auto c : lv.batch_count) pl.length = std::max<std::int64_t>(pl.length, c);
  const std::int64_t L = pl.length, N = static_cast<std::int64_t>(lv.size());
  std::vector<std::int64_t> gather(static_cast<std::size_t>(B * L), N);
  std::vector<float> mask(static_cast<std::size_t>(B * L), 0.0f);
  bool padded = false;
  std::int64_t start = 0;
  for (int b = 0; b < B; ++b) {
    const std::int64_t n = lv.batch_count[b];
    padded = padded || n < L;
    for (std::int64_t i = 0; i < L; ++i) {
      if (i < n) gather[b * L + i] = start + i;
      else mask[b * L + i] = kMaskValue;
    }
    start += n;
  }
  pl.gather = std::move(gather);
  if (padded) pl.mask = std::move(mask);
  return pl;
}

}  // namespace

OctreeContext buildOctreeContext(const Octree& octree, const ModelConfig& cfg) {
  if (octree.getDepth() != cfg.octree_depth)
    throw InvalidInputError("octree depth " + std::to_string(octree.getDepth()) + " differs from the model's " +
                            "octree_depth " + std::to_string(cfg.octree_depth));
  if (octree.getBatchSize() < 1) throw InvalidInputError("the octree holds no clouds");
  OctreeContext ctx;
  ctx.batch_size = octree.getBatchSize();
  ctx.depth = octree.getDepth();
  const int coarsest = cfg.getPyramidDepth(cfg.num_pyramid_levels - 1);
  for (int d = coarsest; d <= ctx.depth; ++d) {
    const OctreeLevel& lv = octree.getLevel(d);
    DepthTables dt;
    dt.depth = d;
    dt.size = static_cast<std::int64_t>(lv.size());
    dt.neighbours = gatherTable(lv.neighbours, dt.size);
    if (d < ctx.depth) dt.children = gatherTable(lv.children, static_cast<std::int64_t>(octree.getLevel(d + 1).size()));
    dt.batch_count.assign(lv.batch_count.begin(), lv.batch_count.end());
    ctx.tables.emplace(d, std::move(dt));
  }
  ctx.input_feature = octree.getInputFeatureP();

  const OctreeLevel& stage = octree.getLevel(cfg.getStageDepth());
  ctx.octf_windows.emplace(1, buildWindows(stage, ctx.batch_size, cfg.patch_size, 1, false));
  if (cfg.dilation != 1)
    ctx.octf_windows.emplace(cfg.dilation, buildWindows(stage, ctx.batch_size, cfg.patch_size, cfg.dilation, false));
  for (int j = 0; j < cfg.num_pyramid_levels; ++j) {
    ctx.levels.push_back(buildLevel(octree, cfg, cfg.getPyramidDepth(j)));
    ctx.pool.push_back(buildPool(octree.getLevel(cfg.getPyramidDepth(j)), ctx.batch_size));
  }
  ctx.rtsa = buildRtsa(ctx.levels, ctx.batch_size);
  return ctx;
}

}  // namespace model
}  // namespace pcl_hfl
