// SPDX-License-Identifier: BSD-3-Clause
#include "visualization/plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace visualization {

namespace {

std::string tickLabel(double v, int decimals) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, std::abs(v) < 1e-12 ? 0.0 : v);
  return buf;
}

}  // namespace

Rgb paletteColour(std::size_t i) {
  static const Rgb palette[] = {{31, 119, 180}, {214, 39, 40}, {44, 160, 44}, {255, 127, 14},
                                {148, 103, 189}, {140, 86, 75}, {227, 119, 194}, {23, 190, 207}};
  return palette[i % (sizeof(palette) / sizeof(palette[0]))];
}

double niceTick(double min, double max, int ticks) {
  const double span = max > min ? max - min : 1.0;
  const double raw = span / std::max(1, ticks);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * mag >= raw) return m * mag;
  return 10.0 * mag;
}

std::string renderPlot(const PlotSpec& spec) {
  const Rgb white{255, 255, 255}, black{0, 0, 0}, grid{225, 225, 225};
  const int left = 100, right = spec.y_right ? 100 : 30, top = 60, bottom = 80;
  Canvas cv(spec.width, spec.height, white);
  const double pw = spec.width - left - right, ph = spec.height - top - bottom;
  PlotSpec s = spec;
  if (s.equal_aspect) {  // metres per pixel equal on both axes
    const double per_px = std::max((s.x.max - s.x.min) / pw, (s.y.max - s.y.min) / ph);
    const double cx = 0.5 * (s.x.min + s.x.max), cy = 0.5 * (s.y.min + s.y.max);
    s.x.min = cx - 0.5 * per_px * pw;
    s.x.max = cx + 0.5 * per_px * pw;
    s.y.min = cy - 0.5 * per_px * ph;
    s.y.max = cy + 0.5 * per_px * ph;
  }
  auto span = [](const PlotAxis& a) { return a.max > a.min ? a.max - a.min : 1.0; };
  auto px = [&](double x) { return left + (x - s.x.min) / span(s.x) * pw; };
  auto pyOf = [&](const PlotAxis& a) { return [&, a](double y) { return top + (1.0 - (y - a.min) / span(a)) * ph; }; };
  const auto py = pyOf(s.y);

  // Grid and tick labels, on multiples of the tick.
  for (double x = std::ceil(s.x.min / s.x.tick - 1e-9) * s.x.tick; x <= s.x.max + 1e-9 * span(s.x); x += s.x.tick) {
    cv.line(px(x), top, px(x), top + ph, grid);
    const std::string t = tickLabel(x, s.x.decimals);
    cv.text(static_cast<int>(px(x)) - Canvas::textWidth(t) / 2, top + static_cast<int>(ph) + 10, t, black);
  }
  const Rgb left_colour = s.y_right && !s.series.empty() ? s.series.front().colour : black;
  for (double y = std::ceil(s.y.min / s.y.tick - 1e-9) * s.y.tick; y <= s.y.max + 1e-9 * span(s.y); y += s.y.tick) {
    cv.line(left, py(y), left + pw, py(y), grid);
    const std::string t = tickLabel(y, s.y.decimals);
    cv.text(left - 10 - Canvas::textWidth(t), static_cast<int>(py(y)) - 7, t, left_colour);
  }
  if (s.y_right) {
    const auto pr = pyOf(*s.y_right);
    Rgb right_colour = black;
    for (const auto& series : s.series)
      if (series.right_axis) right_colour = series.colour;
    for (double y = s.y_right->min; y <= s.y_right->max + 1e-9 * span(*s.y_right); y += s.y_right->tick) {
      const std::string t = tickLabel(y, s.y_right->decimals);
      cv.text(left + static_cast<int>(pw) + 10, static_cast<int>(pr(y)) - 7, t, right_colour);
    }
    cv.line(left + pw, top, left + pw, top + ph, black, 2);
    cv.text(s.width - 10 - Canvas::textWidth(s.y_right->title), 35, s.y_right->title, right_colour);
  }
  cv.line(left, top, left, top + ph, black, 2);
  cv.line(left, top + ph, left + pw, top + ph, black, 2);
  cv.text(left + static_cast<int>(pw) / 2 - Canvas::textWidth(s.x.title) / 2, s.height - 35, s.x.title, black);
  cv.text(10, 35, s.y.title, left_colour);
  cv.text(s.width / 2 - Canvas::textWidth(s.title) / 2, 8, s.title, black);

  // Series, clipped to the plot area.
  for (const auto& series : s.series) {
    const auto y_of = series.right_axis && s.y_right ? pyOf(*s.y_right) : py;
    auto inside = [&](double x, double y) {
      return std::isfinite(x) && std::isfinite(y) && px(x) >= left - 1 && px(x) <= left + pw + 1 && y_of(y) >= top - 1 &&
             y_of(y) <= top + ph + 1;
    };
    for (std::size_t i = 1; series.lines && i < series.points.size(); i += series.segments ? 2 : 1) {
      const auto& a = series.points[i - 1];
      const auto& b = series.points[i];
      if (inside(a.first, a.second) && inside(b.first, b.second))
        cv.line(px(a.first), y_of(a.second), px(b.first), y_of(b.second), series.colour, series.segments ? 1 : 3);
    }
    if (series.markers)
      for (const auto& p : series.points)
        if (inside(p.first, p.second)) {
          const int x = static_cast<int>(px(p.first)), y = static_cast<int>(y_of(p.second)), m = series.marker_size;
          cv.fillRect(x - m, y - m, x + m, y + m, series.colour);
        }
  }
  // Legend, lower right inside the plot.
  // As wide as its longest label, which is cut only where it would leave the plot.
  const std::size_t max_chars = static_cast<std::size_t>(std::max(1, (static_cast<int>(pw) - 60) / Canvas::textWidth("x")));
  int labelled = 0, widest = 0;
  for (const auto& series : s.series)
    if (!series.label.empty()) {
      ++labelled;
      widest = std::max(widest, Canvas::textWidth(series.label.substr(0, max_chars)));
    }
  int row = 0;
  for (const auto& series : s.series) {
    if (series.label.empty()) continue;
    const int ly = top + static_cast<int>(ph) - 24 * (labelled - row++) - 10;
    const int lx = left + static_cast<int>(pw) - 50 - widest;
    cv.fillRect(lx, ly + 4, lx + 30, ly + 9, series.colour);
    cv.text(lx + 40, ly, series.label.substr(0, max_chars), black);
  }
  return cv.encodePng();
}

PlotSpec mapPlot(const std::string& title, const std::vector<std::pair<double, double>>& xy) {
  if (xy.empty()) throw InvalidInputError("map picture: no positions to draw");
  double x0 = xy[0].first, x1 = x0, y0 = xy[0].second, y1 = y0;
  for (const auto& [x, y] : xy) {
    x0 = std::min(x0, x);
    x1 = std::max(x1, x);
    y0 = std::min(y0, y);
    y1 = std::max(y1, y);
  }
  const double margin = 0.05 * std::max({x1 - x0, y1 - y0, 1.0});
  PlotSpec plot;
  plot.title = title;
  plot.width = plot.height = 900;
  plot.equal_aspect = true;
  const double tick = niceTick(0.0, std::max(x1 - x0, y1 - y0) + 2 * margin, 6);
  plot.x = {"X (M)", x0 - margin, x1 + margin, tick, tick < 1 ? 1 : 0};
  plot.y = {"Y (M)", y0 - margin, y1 + margin, tick, tick < 1 ? 1 : 0};
  return plot;
}

}  // namespace visualization
}  // namespace pcl_hfl
