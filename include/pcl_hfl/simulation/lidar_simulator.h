// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file lidar_simulator.h The scanner mechanism: fires a pattern from a moving platform into an EmbreeScene and
 *  turns hits into returns, the way a real sensor does. Per pulse: a dropout draw, a direction inside the divergence
 *  cone, then a walk along the beam through foliage volumes (Beer-Lambert free paths give partial returns inside
 *  crowns, and the rest of the beam may go on to give further returns) to a solid surface; each return is kept if
 *  its reflected power is above the sensor's floor (range_max scales with sqrt(reflectivity x cos incidence)) and
 *  gets Gaussian range noise. Every random draw is keyed on (seed, frame, firing), and pulses are processed in
 *  blocks whose outputs are concatenated in firing order, so scans are identical at any thread count. */
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <pcl_hfl/simulation/embree_scene.h>
#include <pcl_hfl/simulation/scanner_model.h>
#include <pcl_hfl/simulation/trajectory.h>

namespace pcl_hfl {
namespace simulation {

/** Which frame the points of a scan are expressed in. */
enum class PointFrame {
  kRaw,        ///< each point in the sensor frame at its own firing time (what a driver outputs: not deskewed)
  kDeskewed,   ///< all points in the sensor frame at the scan's reference time (motion compensated)
  kMap         ///< map frame (georeferenced with the true pose of each firing, as an aerial survey is)
};

struct ScanPoint {
  Eigen::Vector3f position = Eigen::Vector3f::Zero();
  float intensity = 0.0f;  ///< 0..255, reflectivity x cos(incidence) x remaining beam energy
  float time = 0.0f;       ///< seconds after the scan's reference time
  Material label = Material::kSoil;
  std::uint16_t channel = 0;
  std::uint8_t return_index = 0;  ///< 0 = first return of its pulse
};

struct Scan {
  std::uint64_t frame = 0;
  double time = 0.0;  ///< reference time (the frame's first firing), on the trajectory's clock
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  ///< map_T_sensor at the reference time
  std::vector<ScanPoint> points;
  std::size_t pulses = 0;  ///< pulses fired
  std::size_t rays = 0;    ///< Embree ray queries made (more than pulses where beams cross foliage)
};

class LidarSimulator {
 public:
  /** \p scene must outlive the simulator and be built over the region the frames reach. */
  LidarSimulator(const EmbreeScene& scene, const ScannerModel& model, std::uint64_t seed);

  void setFoliageFactor(float factor) { foliage_factor_ = factor; }
  float getFoliageFactor() const { return foliage_factor_; }
  void setTraversalMode(TraversalMode mode) { mode_ = mode; }
  TraversalMode getTraversalMode() const { return mode_; }
  void setPointFrame(PointFrame frame) { point_frame_ = frame; }
  PointFrame getPointFrame() const { return point_frame_; }
  /** OpenMP threads for one frame (0 = pcl_hfl::getNumThreads()). */
  void setThreads(int threads) { threads_ = threads; }
  const ScannerModel& getModel() const { return model_; }

  /** map_T_sensor of the platform pose at \p time (applies the mount, turned by its spin at that time). */
  Eigen::Isometry3d sensorPose(const Eigen::Isometry3d& platform, double time) const;
  /** Simulates frame \p frame, starting at \p start on the trajectory's clock. */
  void scan(const Trajectory& platform, std::uint64_t frame, double start, Scan& out) const;
  /** Furthest any return can lie from the sensor, metres (scene regions must extend this far). */
  double reach() const;

 private:
  const EmbreeScene& scene_;
  ScannerModel model_;
  std::uint64_t seed_;
  float foliage_factor_ = 1.0f;
  TraversalMode mode_ = TraversalMode::kSingle;
  PointFrame point_frame_ = PointFrame::kRaw;
  int threads_ = 0;
};

}  // namespace simulation
}  // namespace pcl_hfl
