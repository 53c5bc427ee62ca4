// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Reading back the PNGs pcl_hfl writes (8-bit RGB, one IDAT, filter 0), so tests can check what a picture shows.
#include <cstdint>
#include <string>
#include <vector>

#include <zlib.h>

namespace pcl_hfl_test {

struct PngPixels {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  ///< width * height * 3, empty when the bytes are not such a PNG
};

inline std::uint32_t pngU32(const std::string& s, std::size_t at) {
  return (std::uint32_t(std::uint8_t(s[at])) << 24) | (std::uint32_t(std::uint8_t(s[at + 1])) << 16) |
         (std::uint32_t(std::uint8_t(s[at + 2])) << 8) | std::uint32_t(std::uint8_t(s[at + 3]));
}

inline PngPixels decodePng(const std::string& png) {
  PngPixels out;
  if (png.size() < 45 || png.compare(12, 4, "IHDR") != 0 || png.compare(37, 4, "IDAT") != 0) return out;
  const int w = static_cast<int>(pngU32(png, 16)), h = static_cast<int>(pngU32(png, 20));
  const std::size_t z = pngU32(png, 33);
  if (png.size() < 41 + z) return out;
  std::vector<std::uint8_t> raw(static_cast<std::size_t>(h) * (w * 3 + 1));
  uLongf size = static_cast<uLongf>(raw.size());
  if (uncompress(raw.data(), &size, reinterpret_cast<const Bytef*>(png.data() + 41), static_cast<uLong>(z)) != Z_OK ||
      size != raw.size())
    return out;
  out.width = w;
  out.height = h;
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* row = raw.data() + static_cast<std::size_t>(y) * (w * 3 + 1);
    if (row[0] != 0) return PngPixels();
    out.rgb.insert(out.rgb.end(), row + 1, row + 1 + w * 3);
  }
  return out;
}

/** Pixels of exactly this colour. */
inline std::size_t countColour(const PngPixels& p, std::uint8_t r, std::uint8_t g, std::uint8_t b) {
  std::size_t n = 0;
  for (std::size_t i = 0; i + 2 < p.rgb.size(); i += 3) n += p.rgb[i] == r && p.rgb[i + 1] == g && p.rgb[i + 2] == b;
  return n;
}

}  // namespace pcl_hfl_test
