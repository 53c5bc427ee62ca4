// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/features/attention_windows.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/octree/octree.h>

#include "visualization/png_canvas.h"

namespace pcl_hfl {

namespace {

using visualization::Canvas;
using visualization::Rgb;

// Neighbouring windows get far-apart hues (golden-ratio steps), so window borders show.
Rgb windowColour(std::int64_t w) {
  const double h = std::fmod(0.618033988749895 * static_cast<double>(w), 1.0) * 6.0;
  const double f = h - std::floor(h), v = 0.95, s = 0.85;
  const double p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  double r = v, g = t, b = p;
  switch (static_cast<int>(h) % 6) {
    case 1: r = q; g = v; b = p; break;
    case 2: r = p; g = v; b = t; break;
    case 3: r = p; g = q; b = v; break;
    case 4: r = t; g = p; b = v; break;
    case 5: r = v; g = p; b = q; break;
    default: break;
  }
  return {static_cast<std::uint8_t>(255 * r), static_cast<std::uint8_t>(255 * g), static_cast<std::uint8_t>(255 * b)};
}

std::string levelName(const AttentionWindowLevel& l) {
  return "d" + std::to_string(l.depth) + (l.dilation > 1 ? "_dil" + std::to_string(l.dilation) : "");
}

std::string colouredPcd(const PointMatrix& points, const std::vector<std::int64_t>& window) {
  const std::size_t n = static_cast<std::size_t>(points.rows());
  std::string out = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\n"
                    "TYPE F F F U\nCOUNT 1 1 1 1\nWIDTH " + std::to_string(n) + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
                    "POINTS " + std::to_string(n) + "\nDATA binary\n";
  const std::size_t head = out.size();
  out.resize(head + n * 16);
  for (std::size_t i = 0; i < n; ++i) {
    const Rgb c = windowColour(window[i]);
    const float xyz[3] = {points(static_cast<Eigen::Index>(i), 0), points(static_cast<Eigen::Index>(i), 1),
                          points(static_cast<Eigen::Index>(i), 2)};
    const std::uint32_t rgb = (std::uint32_t(c.r) << 16) | (std::uint32_t(c.g) << 8) | c.b;
    std::memcpy(&out[head + i * 16], xyz, 12);
    std::memcpy(&out[head + i * 16 + 12], &rgb, 4);
  }
  return out;
}

}  // namespace

AttentionWindows attentionWindows(const DescriptorPipeline& pipeline, const PointMatrix& raw) {
  PreprocessingStats stats;
  const PointMatrix prepared = pipeline.prepare(raw, &stats);
  const ModelConfig& cfg = pipeline.getModel().getConfig();
  Octree octree(cfg.octree_depth);
  octree.build({prepared});
  AttentionWindows out;
  const bool cylindrical = pipeline.getPreprocessing().coordinates == CoordinateSystem::Cylindrical;
  out.points.resize(prepared.rows(), 3);
  for (Eigen::Index i = 0; i < prepared.rows(); ++i) {
    float c[3] = {prepared(i, 0), prepared(i, 1), prepared(i, 2)};
    if (cylindrical) {
      const float cyl[3] = {c[0], c[1], c[2]};
      cylindricalToCartesian(cyl, c);
    }
    out.points.row(i) = stats.transform.inverse(Eigen::Vector3f(c[0], c[1], c[2])).transpose();
  }
  const int K = cfg.patch_size;
  std::vector<std::pair<int, int>> levels{{cfg.getStageDepth(), 1}, {cfg.getStageDepth(), cfg.dilation}};
  for (int j = 0; j < cfg.num_pyramid_levels; ++j) levels.push_back({cfg.getPyramidDepth(j), 1});
  for (const auto& [depth, dilation] : levels) {
    const std::vector<std::int32_t> rows = octree.pointRows(prepared, depth);
    AttentionWindowLevel l;
    l.depth = depth;
    l.dilation = dilation;
    l.window.reserve(rows.size());
    for (const std::int32_t t : rows)
      l.window.push_back(dilation == 1 ? t / K : (t / (K * dilation)) * dilation + t % dilation);
    out.levels.push_back(std::move(l));
  }
  return out;
}

std::vector<std::string> writeAttentionWindows(const std::string& prefix, const AttentionWindows& w) {
  std::vector<std::string> files;
  for (const auto& l : w.levels) {
    files.push_back(prefix + ".windows_" + levelName(l) + ".pcd");
    io::writeFileAtomically(files.back(), colouredPcd(w.points, l.window));
  }
  // Bird's-eye panels, one per level, on one scale.
  const int panel = 420, gap = 10, top = 40;
  const int width = static_cast<int>(w.levels.size()) * (panel + gap) + gap, height = panel + top + gap;
  Canvas cv(width, height, {255, 255, 255});
  Eigen::RowVector3f lo = Eigen::RowVector3f::Zero(), hi = Eigen::RowVector3f::Ones();
  if (w.points.rows() > 0) {
    lo = w.points.colwise().minCoeff();
    hi = w.points.colwise().maxCoeff();
  }
  const float extent = std::max({hi[0] - lo[0], hi[1] - lo[1], 1e-6f});
  for (std::size_t k = 0; k < w.levels.size(); ++k) {
    const int x0 = gap + static_cast<int>(k) * (panel + gap);
    const auto& l = w.levels[k];
    cv.text(x0, 10, "DEPTH " + std::to_string(l.depth) + (l.dilation > 1 ? " DILATED " + std::to_string(l.dilation) : ""),
            {0, 0, 0});
    cv.fillRect(x0, top, x0 + panel - 1, top + panel - 1, {245, 245, 245});
    for (Eigen::Index i = 0; i < w.points.rows(); ++i) {
      const int px = x0 + static_cast<int>((w.points(i, 0) - lo[0]) / extent * (panel - 1));
      const int py = top + panel - 1 - static_cast<int>((w.points(i, 1) - lo[1]) / extent * (panel - 1));
      cv.fillRect(px, py, px + 1, py + 1, windowColour(l.window[static_cast<std::size_t>(i)]));
    }
  }
  files.push_back(prefix + ".windows.png");
  io::writeFileAtomically(files.back(), cv.encodePng());
  return files;
}

}  // namespace pcl_hfl
