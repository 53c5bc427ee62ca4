// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Line charts with labelled axes, units, a title and a legend, drawn on the PNG canvas: the one plotting layer of
// the recall plot, the precision-recall curve and the training curves.
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "visualization/png_canvas.h"

namespace pcl_hfl {
namespace visualization {

struct PlotAxis {
  std::string title;  ///< with its unit, e.g. "AR@N (%)"
  double min = 0.0, max = 1.0;
  double tick = 0.1;  ///< spacing of the labelled ticks
  int decimals = 1;   ///< of the tick labels
};

struct PlotSeries {
  std::string label;
  Rgb colour{0, 0, 0};
  std::vector<std::pair<double, double>> points;  ///< (x, y); non-finite values break the line
  bool markers = true;
  bool right_axis = false;  ///< plotted against PlotSpec::y_right
  bool lines = true;        ///< join the points (false: markers only)
  bool segments = false;    ///< with lines: points 2i and 2i+1 are one segment each, not one polyline
  int marker_size = 3;      ///< half-width of the square markers, pixels
};

struct PlotSpec {
  std::string title;
  PlotAxis x, y;
  std::optional<PlotAxis> y_right;
  std::vector<PlotSeries> series;
  int width = 900, height = 600;
  /** One unit is as long on both axes (maps): the shorter axis range is widened around its centre. */
  bool equal_aspect = false;
};

/** The i-th colour of a qualitative palette (distinct for the first 8). */
Rgb paletteColour(std::size_t i);

/** PNG bytes of the chart. */
std::string renderPlot(const PlotSpec& spec);

/** A tick spacing giving about \p ticks labelled ticks over [min, max] (1, 2 or 5 times a power of ten). */
double niceTick(double min, double max, int ticks = 5);

/** A bird's-eye map chart (900 x 900, equal aspect, metres) over the points \p xy with a 5 % margin: the frame of
 *  the match maps and the loop-closure map; the caller adds the series. \throws InvalidInputError when empty. */
PlotSpec mapPlot(const std::string& title, const std::vector<std::pair<double, double>>& xy);

}  // namespace visualization
}  // namespace pcl_hfl
