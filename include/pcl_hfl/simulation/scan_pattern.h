// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file scan_pattern.h Where and when a lidar fires: the one thing that differs between a spinning Velodyne, a
 *  pushbroom line scanner and a Livox rosette. The scanner mechanism (LidarSimulator) takes any pattern. */
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace pcl_hfl {
namespace simulation {

/** One pulse: when (seconds after the frame start), which way (unit vector in the sensor frame: x forward, y left,
 *  z up) and from which laser. */
struct Firing {
  double time = 0.0;
  Eigen::Vector3f direction = Eigen::Vector3f::UnitX();
  std::uint16_t channel = 0;
};

class ScanPattern {
 public:
  using ConstPtr = std::shared_ptr<const ScanPattern>;
  virtual ~ScanPattern() = default;
  virtual std::string getName() const = 0;
  /** Seconds per frame (one revolution, or one output frame of a non-spinning sensor). */
  virtual double getFramePeriod() const = 0;
  /** Number of lasers (rings of a spinning sensor). */
  virtual int getChannels() const = 0;
  /** The firings of frame \p frame in time order; a non-repetitive pattern differs from frame to frame. */
  virtual void generate(std::uint64_t frame, std::vector<Firing>& firings) const = 0;
};

}  // namespace simulation
}  // namespace pcl_hfl
