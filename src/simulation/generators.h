// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The two world generators behind generateWorld, and the terrain and network helpers they share.
#include <vector>

#include <pcl_hfl/simulation/world.h>

namespace pcl_hfl {
namespace simulation {
namespace detail {

void furnishForest(World& world);
void furnishUrban(World& world);

/** Rolling terrain: two noise scales of amplitude \p relief and a gentle tilt. */
void shapeTerrain(World& world, double relief, std::uint64_t key);
/** Minimum distance from each terrain node to the polyline, within \p reach (others left untouched). */
void nodeDistances(const Terrain& terrain, const std::vector<Eigen::Vector2d>& line, double reach,
                   std::vector<float>& distance);
/** Resamples a polyline every \p step metres (keeps the end points). */
std::vector<Eigen::Vector2d> resample(const std::vector<Eigen::Vector2d>& line, double step, bool closed);

}  // namespace detail
}  // namespace simulation
}  // namespace pcl_hfl
