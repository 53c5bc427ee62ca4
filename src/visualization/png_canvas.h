// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// A tiny RGB raster with lines, rectangles and a 5x7 bitmap font, encoded as PNG with zlib: enough for a recall
// plot without depending on an external plotting program.
#include <cstdint>
#include <string>
#include <vector>

namespace pcl_hfl {
namespace visualization {

struct Rgb {
  std::uint8_t r, g, b;
};

class Canvas {
 public:
  Canvas(int width, int height, Rgb background);
  int width() const { return w_; }
  int height() const { return h_; }
  void pixel(int x, int y, Rgb c);
  Rgb at(int x, int y) const;
  void fillRect(int x0, int y0, int x1, int y1, Rgb c);
  /** Line of the given thickness (square brush). */
  void line(double x0, double y0, double x1, double y1, Rgb c, int thickness = 1);
  /** Text with its top-left corner at (x, y); lowercase is drawn as uppercase; `scale` multiplies the 5x7 glyphs. */
  void text(int x, int y, const std::string& s, Rgb c, int scale = 2);
  static int textWidth(const std::string& s, int scale = 2) { return static_cast<int>(s.size()) * 6 * scale; }
  /** PNG file bytes (8-bit RGB, no interlace). */
  std::string encodePng() const;

 private:
  int w_, h_;
  std::vector<std::uint8_t> rgb_;
};

}  // namespace visualization
}  // namespace pcl_hfl
