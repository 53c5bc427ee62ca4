// SPDX-License-Identifier: BSD-3-Clause
#include "training/tensor_context.h"

#include <algorithm>

namespace pcl_hfl {
namespace model {
namespace {

template <typename T>
at::Tensor tensorOf(const std::vector<T>& v, at::ScalarType type, std::vector<std::int64_t> shape) {
  auto t = at::empty(shape, type);
  std::copy(v.begin(), v.end(), t.data_ptr<T>());
  return t;
}

TensorWindowLayout windowsOf(const WindowLayout& wl) {
  TensorWindowLayout t;
  t.num_tokens = wl.num_tokens;
  t.num_windows = wl.num_windows;
  t.patch = wl.patch;
  t.dilation = wl.dilation;
  t.length = wl.length;
  t.num_padded = wl.num_padded;
  t.relay = wl.relay;
  t.rpe_rows = wl.rpe_rows;
  t.rpe_bound = wl.rpe_bound;
  t.rpe_xyz = tensorOf(wl.rpe_xyz, at::kLong, {wl.num_windows, wl.length, 3});
  const std::int64_t nl = static_cast<std::int64_t>(wl.leaky.size());
  t.leaky = tensorOf(wl.leaky, at::kLong, {nl});
  t.leaky_list = wl.leaky;
  t.leaky_mask = tensorOf(wl.leaky_mask, at::kFloat, {nl, 1, wl.length, wl.length});
  return t;
}

}  // namespace

TensorContext toTensorContext(const OctreeContext& ctx) {
  TensorContext t;
  t.batch_size = ctx.batch_size;
  t.depth = ctx.depth;
  t.input_feature = tensorOf(ctx.input_feature, at::kFloat, {static_cast<std::int64_t>(ctx.input_feature.size() / 3), 3});
  for (const auto& [d, dt] : ctx.tables) {
    TensorDepthTables tt;
    tt.depth = dt.depth;
    tt.size = dt.size;
    tt.neighbours = tensorOf(dt.neighbours, at::kInt, {dt.size, 27});
    tt.neighbours_t = tt.neighbours.t().contiguous();
    if (!dt.children.empty())
      tt.children = tensorOf(dt.children, at::kInt, {static_cast<std::int64_t>(dt.children.size() / 8), 8});
    tt.batch_count = dt.batch_count;
    t.tables.emplace(d, std::move(tt));
  }
  for (const auto& [dil, wl] : ctx.octf_windows) t.octf_windows.emplace(dil, windowsOf(wl));
  for (const auto& ll : ctx.levels) {
    TensorLevelLayout tl;
    tl.depth = ll.depth;
    tl.windows = windowsOf(ll.windows);
    tl.pool_weights = tensorOf(ll.pool_weights, at::kFloat, {ll.windows.num_windows, 1, ll.windows.patch});
    if (!ll.adape_stats.empty()) tl.adape_stats = tensorOf(ll.adape_stats, at::kFloat, {ll.windows.num_windows, 9});
    tl.owner = ll.owner;
    t.levels.push_back(std::move(tl));
  }
  const std::int64_t B = ctx.batch_size, L = ctx.rtsa.length;
  t.rtsa.length = L;
  t.rtsa.gather = tensorOf(ctx.rtsa.gather, at::kLong, {static_cast<std::int64_t>(ctx.rtsa.gather.size())});
  t.rtsa.scatter = tensorOf(ctx.rtsa.scatter, at::kLong, {static_cast<std::int64_t>(ctx.rtsa.scatter.size())});
  if (!ctx.rtsa.mask.empty()) t.rtsa.mask = tensorOf(ctx.rtsa.mask, at::kFloat, {B, 1, L, L});
  for (const auto& pl : ctx.pool) {
    TensorPoolLayout tp;
    tp.length = pl.length;
    tp.gather = tensorOf(pl.gather, at::kLong, {static_cast<std::int64_t>(pl.gather.size())});
    if (!pl.mask.empty()) tp.mask = tensorOf(pl.mask, at::kFloat, {B, 1, pl.length});
    t.pool.push_back(std::move(tp));
  }
  return t;
}

TensorContext buildTensorContext(const Octree& octree, const ModelConfig& cfg) {
  return toTensorContext(buildOctreeContext(octree, cfg));
}

}  // namespace model
}  // namespace pcl_hfl
