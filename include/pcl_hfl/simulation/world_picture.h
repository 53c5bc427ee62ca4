// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file world_picture.h Pictures of what was simulated: the bird's-eye world.png (terrain, trails or streets,
 *  buildings, crowns, cars, the ground runs and the aerial coverage), and point clouds seen from above or from the
 *  side, for looking at scans and submaps without a viewer. Both return PNG file bytes. */
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include <pcl_hfl/simulation/world.h>

namespace pcl_hfl {
namespace simulation {

struct MapOverlay {
  std::vector<std::pair<std::string, std::vector<Eigen::Vector2d>>> runs;  ///< name, positions
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> flight_lines;
  double swath_half_width = 0.0;  ///< aerial coverage on each side of a flight line, metres
};

/** Bird's-eye view of \p state, north up, at most \p max_pixels on the longer side. */
std::string renderWorldPng(const World& world, const WorldState& state, const MapOverlay& overlay,
                           int max_pixels = 1400);

enum class PictureView { kTop, kSide };

struct PointLayer {
  std::string label;
  std::vector<Eigen::Vector3f> points;
  bool colour_by_height = true;  ///< otherwise the fixed colour below
  std::uint8_t r = 0, g = 0, b = 0;
};

/** The layers projected onto x-y (top) or x-z (side), fitted into \p width x \p height, with a title and legend. */
std::string renderPointsPng(const std::vector<PointLayer>& layers, PictureView view, int width, int height,
                            const std::string& title);

}  // namespace simulation
}  // namespace pcl_hfl
