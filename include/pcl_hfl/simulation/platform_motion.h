// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file platform_motion.h How sensors move through a world: a person walking with a handheld or backpack lidar
 *  (gait bob and sway), a car keeping its lane, a drone flying a lawnmower survey at a height above the canopy.
 *  Each turns a route into a densely sampled Trajectory. */
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <pcl_hfl/simulation/trajectory.h>
#include <pcl_hfl/simulation/world.h>

namespace pcl_hfl {
namespace simulation {

enum class Platform { kHandheld, kBackpack, kVehicle, kDrone };
std::string toString(Platform platform);
/** "handheld", "backpack", "vehicle" or "drone". \throws InvalidInputError otherwise. */
Platform parsePlatform(const std::string& name);

struct PlatformMotion {
  Platform platform = Platform::kHandheld;
  double speed = 1.3;          ///< m/s (mean; varies by +-8 %)
  double height = 1.6;         ///< sensor height above the ground, metres (drone: above the canopy)
  double bob = 0.03;           ///< vertical gait amplitude, metres
  double step_hz = 1.8;        ///< gait frequency
  double sway_deg = 3.0;       ///< roll/pitch/yaw sway amplitude, degrees
  double lateral = 0.4;        ///< wander across the path (walkers) or lane offset (vehicles, to the right), metres
  double corner_radius = 3.0;  ///< metres over which route corners are smoothed
  double sample_hz = 100.0;    ///< trajectory samples per second

  /** Typical motion of \p platform. */
  static PlatformMotion preset(Platform platform);
};

/** Follows \p route (a polyline in the map frame) at ground level with \p motion; \p key decorrelates runs. The
 *  clock starts at 0. \throws InvalidInputError for routes shorter than 2 m. */
Trajectory followRoute(const World& world, const std::vector<Eigen::Vector2d>& route, const PlatformMotion& motion,
                       std::uint64_t key);

struct LawnmowerSurvey {
  Trajectory trajectory;
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> lines;  ///< flight lines (start, end) for pictures
};

/** East-west lines \p spacing apart over \p area, flown alternately at \p motion.height above the smoothed surface
 *  top (canopy or roofs). */
LawnmowerSurvey flyLawnmower(const World& world, const Eigen::AlignedBox2d& area, double spacing,
                             const PlatformMotion& motion, std::uint64_t key);

}  // namespace simulation
}  // namespace pcl_hfl
