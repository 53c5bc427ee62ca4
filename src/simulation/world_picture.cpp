// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/world_picture.h>

#include <algorithm>
#include <cmath>

#include <pcl_hfl/exceptions.h>

#include "visualization/png_canvas.h"

namespace pcl_hfl {
namespace simulation {

namespace {
using visualization::Canvas;
using visualization::Rgb;

Rgb blend(Rgb a, Rgb b, double t) {
  auto mix = [t](std::uint8_t x, std::uint8_t y) {
    return static_cast<std::uint8_t>(std::lround(x + (static_cast<double>(y) - x) * t));
  };
  return {mix(a.r, b.r), mix(a.g, b.g), mix(a.b, b.b)};
}

/** A perceptual-ish ramp from dark blue through green to yellow, t in [0, 1]. */
Rgb ramp(double t) {
  t = std::clamp(t, 0.0, 1.0);
  const Rgb stops[5] = {{68, 1, 84}, {59, 82, 139}, {33, 145, 140}, {94, 201, 98}, {253, 231, 37}};
  const double s = t * 4.0;
  const int i = std::min(3, static_cast<int>(s));
  return blend(stops[i], stops[i + 1], s - i);
}

const Rgb kRunColours[] = {{230, 25, 75}, {0, 130, 200}, {245, 130, 48}, {145, 30, 180},
                           {240, 50, 230}, {128, 0, 0}, {0, 0, 128}, {170, 110, 40}};

void disc(Canvas& c, double cx, double cy, double r, Rgb colour) {
  const int x0 = static_cast<int>(std::floor(cx - r)), x1 = static_cast<int>(std::ceil(cx + r));
  const int y0 = static_cast<int>(std::floor(cy - r)), y1 = static_cast<int>(std::ceil(cy + r));
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x)
      if ((x - cx) * (x - cx) + (y - cy) * (y - cy) <= r * r) c.pixel(x, y, colour);
}

void legendBox(Canvas& c, const std::vector<std::pair<std::string, Rgb>>& entries, int x, int y) {
  int w = 0;
  for (const auto& e : entries) w = std::max(w, Canvas::textWidth(e.first, 2));
  c.fillRect(x, y, x + w + 40, y + 8 + 20 * static_cast<int>(entries.size()), {255, 255, 255});
  for (std::size_t i = 0; i < entries.size(); ++i) {
    const int yy = y + 6 + 20 * static_cast<int>(i);
    c.fillRect(x + 6, yy + 2, x + 26, yy + 12, entries[i].second);
    c.text(x + 32, yy, entries[i].first, {0, 0, 0}, 2);
  }
}
}  // namespace

std::string renderWorldPng(const World& world, const WorldState& state, const MapOverlay& overlay, int max_pixels) {
  if (max_pixels < 64) throw InvalidInputError("renderWorldPng: at least 64 pixels");
  const Terrain& terrain = world.getTerrain();
  const double sx = terrain.getSizeX(), sy = terrain.getSizeY();
  const double scale = max_pixels / std::max(sx, sy);
  const int w = std::max(1, static_cast<int>(std::lround(sx * scale)));
  const int h = std::max(1, static_cast<int>(std::lround(sy * scale)));
  Canvas c(w, h, {255, 255, 255});
  auto px = [&](double x) { return x * scale; };
  auto py = [&](double y) { return (sy - y) * scale; };

  // Terrain: surface colour, hill shading from the north-west, a height tint.
  const Eigen::Vector2f range = terrain.getHeightRange();
  const double span = std::max(1.0f, range.y() - range.x());
  const Eigen::Vector3d light = Eigen::Vector3d(-1, 1, 2).normalized();
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double mx = (x + 0.5) / scale, my = sy - (y + 0.5) / scale;
      Rgb base;
      switch (terrain.getSurface(mx, my)) {
        case Material::kTrail: base = {214, 190, 140}; break;
        case Material::kRoad: base = {80, 80, 86}; break;
        case Material::kSidewalk: base = {180, 180, 176}; break;
        default: base = {150, 165, 110}; break;
      }
      const double shade = 0.6 + 0.4 * std::max(0.0, terrain.getNormal(mx, my).dot(light));
      const double tint = (terrain.getHeight(mx, my) - range.x()) / span;
      const Rgb lit = {static_cast<std::uint8_t>(base.r * shade), static_cast<std::uint8_t>(base.g * shade),
                       static_cast<std::uint8_t>(base.b * shade)};
      c.pixel(x, y, blend(lit, {255, 250, 235}, 0.25 * tint));
    }

  // Aerial coverage: a light blue wash under each flight line's swath.
  if (overlay.swath_half_width > 0)
    for (const auto& line : overlay.flight_lines) {
      const double x0 = std::min(line.first.x(), line.second.x()), x1 = std::max(line.first.x(), line.second.x());
      const double yc = line.first.y(), hw = overlay.swath_half_width;
      for (int y = std::max(0, static_cast<int>(py(yc + hw))); y <= std::min(h - 1, static_cast<int>(py(yc - hw))); ++y)
        for (int x = std::max(0, static_cast<int>(px(x0))); x <= std::min(w - 1, static_cast<int>(px(x1))); ++x)
          c.pixel(x, y, blend(c.at(x, y), {120, 200, 255}, 0.12));
    }

  for (const auto& m : world.getStaticMeshes()) {
    c.fillRect(static_cast<int>(px(m.bounds.min().x())), static_cast<int>(py(m.bounds.max().y())),
               static_cast<int>(px(m.bounds.max().x())), static_cast<int>(py(m.bounds.min().y())), {120, 110, 125});
  }

  const auto& protos = world.getPrototypes();
  // Small things first so crowns cover them, as from the air.
  for (int pass = 0; pass < 2; ++pass)
    for (const auto& inst : state.instances) {
      const ObjectPrototype& p = protos[inst.prototype];
      const bool tree = p.kind == ObjectKind::kTree;
      if ((pass == 1) != tree) continue;
      const double x = px(inst.position.x()), y = py(inst.position.y()), r = p.radius * inst.scale * scale;
      const double cx = std::cos(inst.yaw), sy_ = std::sin(inst.yaw);
      switch (p.kind) {
        case ObjectKind::kTree: {
          const bool conifer = p.name.rfind("pine", 0) == 0;
          disc(c, x, y, std::max(1.0, 0.8 * r), conifer ? Rgb{20, 80, 40} : Rgb{40, 120, 40});
          disc(c, x, y, std::max(0.5, 0.3 * r), conifer ? Rgb{30, 100, 50} : Rgb{70, 150, 60});
          break;
        }
        case ObjectKind::kShrub: disc(c, x, y, std::max(0.8, r), {110, 160, 70}); break;
        case ObjectKind::kLog:
          c.line(x - cx * r, y + sy_ * r, x + (p.name.find("_fallen") != std::string::npos ? 2 * cx * r : cx * r),
                 y - (p.name.find("_fallen") != std::string::npos ? 2 * sy_ * r : sy_ * r), {120, 70, 30},
                 std::max(1, static_cast<int>(0.6 * scale)));
          break;
        case ObjectKind::kStump: disc(c, x, y, std::max(1.0, 0.5 * scale), {120, 70, 30}); break;
        case ObjectKind::kPole: disc(c, x, y, std::max(1.0, 0.3 * scale), {20, 20, 20}); break;
        case ObjectKind::kCar: {
          const double half = 0.5 * p.radius * inst.scale * scale;
          c.line(x - cx * half, y + sy_ * half, x + cx * half, y - sy_ * half, {200, 40, 40},
                 std::max(1, static_cast<int>(1.8 * scale)));
          break;
        }
      }
    }

  for (const auto& r : world.getTestRegions()) {  // dashed magenta outline
    const double x0 = px(r.min().x()), x1 = px(r.max().x()), y0 = py(r.max().y()), y1 = py(r.min().y());
    for (double t = 0; t < 1.0; t += 0.04) {
      const double a = t, b = t + 0.02;
      c.line(x0 + (x1 - x0) * a, y0, x0 + (x1 - x0) * b, y0, {230, 0, 200}, 2);
      c.line(x0 + (x1 - x0) * a, y1, x0 + (x1 - x0) * b, y1, {230, 0, 200}, 2);
      c.line(x0, y0 + (y1 - y0) * a, x0, y0 + (y1 - y0) * b, {230, 0, 200}, 2);
      c.line(x1, y0 + (y1 - y0) * a, x1, y0 + (y1 - y0) * b, {230, 0, 200}, 2);
    }
  }
  for (const auto& line : overlay.flight_lines)
    c.line(px(line.first.x()), py(line.first.y()), px(line.second.x()), py(line.second.y()), {0, 170, 230}, 1);

  std::vector<std::pair<std::string, Rgb>> legend;
  for (std::size_t k = 0; k < overlay.runs.size(); ++k) {
    const Rgb colour = kRunColours[k % (sizeof(kRunColours) / sizeof(kRunColours[0]))];
    const auto& pts = overlay.runs[k].second;
    for (std::size_t i = 1; i < pts.size(); ++i)
      c.line(px(pts[i - 1].x()), py(pts[i - 1].y()), px(pts[i].x()), py(pts[i].y()), colour, 3);
    if (!pts.empty()) disc(c, px(pts.front().x()), py(pts.front().y()), 5, colour);
    legend.emplace_back(overlay.runs[k].first, colour);
  }
  if (!overlay.flight_lines.empty()) legend.emplace_back("aerial lines", Rgb{0, 170, 230});
  if (!world.getTestRegions().empty()) legend.emplace_back("test regions", Rgb{230, 0, 200});
  legendBox(c, legend, 8, 8);

  // Title and a 100 m scale bar at the bottom left.
  const std::string title = toString(world.getOptions().kind) + " " + std::to_string(static_cast<int>(sx)) + " x " +
                            std::to_string(static_cast<int>(sy)) + " m  seed " + std::to_string(world.getOptions().seed) +
                            "  day " + std::to_string(state.day);
  c.fillRect(8, h - 44, 16 + Canvas::textWidth(title, 2), h - 8, {255, 255, 255});
  c.text(12, h - 40, title, {0, 0, 0}, 2);
  const double bar = 100.0 * scale;
  c.fillRect(12, h - 20, 12 + static_cast<int>(bar), h - 14, {0, 0, 0});
  c.text(16 + static_cast<int>(bar), h - 24, "100 m", {0, 0, 0}, 1);
  return c.encodePng();
}

std::string renderPointsPng(const std::vector<PointLayer>& layers, PictureView view, int width, int height,
                            const std::string& title) {
  if (width < 64 || height < 64) throw InvalidInputError("renderPointsPng: at least 64 x 64 pixels");
  Eigen::AlignedBox3f box;
  for (const auto& l : layers)
    for (const auto& p : l.points) box.extend(p);
  Canvas c(width, height, {255, 255, 255});
  const int margin = 40;
  if (!box.isEmpty()) {
    const int u_axis = 0, v_axis = view == PictureView::kTop ? 1 : 2;
    const double du = std::max(1e-3f, box.sizes()(u_axis)), dv = std::max(1e-3f, box.sizes()(v_axis));
    const double s = std::min((width - 2.0 * margin) / du, (height - 2.0 * margin) / dv);
    const double zspan = std::max(1e-3f, box.sizes().z());
    for (const auto& l : layers) {
      const Rgb fixed{l.r, l.g, l.b};
      for (const auto& p : l.points) {
        const int x = margin + static_cast<int>((p(u_axis) - box.min()(u_axis)) * s);
        const int y = height - margin - static_cast<int>((p(v_axis) - box.min()(v_axis)) * s);
        c.pixel(x, y, l.colour_by_height ? ramp((p.z() - box.min().z()) / zspan) : fixed);
      }
    }
    const int bar = static_cast<int>(10.0 * s);
    c.fillRect(margin, height - 16, margin + bar, height - 12, {0, 0, 0});
    c.text(margin + bar + 6, height - 20, "10 m", {0, 0, 0}, 1);
  }
  c.text(8, 8, title, {0, 0, 0}, 2);
  std::vector<std::pair<std::string, Rgb>> legend;
  for (const auto& l : layers)
    if (!l.label.empty()) legend.emplace_back(l.label, l.colour_by_height ? ramp(0.6) : Rgb{l.r, l.g, l.b});
  if (!legend.empty()) legendBox(c, legend, 8, 30);
  return c.encodePng();
}

}  // namespace simulation
}  // namespace pcl_hfl
