// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file trajectory.h A platform's motion: time-stamped poses (map_T_platform) sampled densely enough that
 *  interpolating between them reproduces walking sway, vehicle turns and drone lines; the lidar asks it for the pose
 *  at every firing, which is what makes motion distortion. */
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace pcl_hfl {
namespace simulation {

class Trajectory {
 public:
  using Ptr = std::shared_ptr<Trajectory>;
  using ConstPtr = std::shared_ptr<const Trajectory>;

  /** Appends a pose; times must increase. \throws InvalidInputError otherwise. */
  void addPose(double time, const Eigen::Isometry3d& pose);
  /** Pose at \p time: linear in position, spherical-linear in rotation, clamped to the ends.
   *  \throws InvalidInputError on an empty trajectory. */
  Eigen::Isometry3d poseAt(double time) const;

  std::size_t size() const { return times_.size(); }
  bool empty() const { return times_.empty(); }
  double getStartTime() const { return times_.empty() ? 0.0 : times_.front(); }
  double getEndTime() const { return times_.empty() ? 0.0 : times_.back(); }
  const std::vector<double>& getTimes() const { return times_; }
  const std::vector<Eigen::Vector3d>& getPositions() const { return positions_; }
  /** Length of the path travelled, metres. */
  double length() const;
  /** Horizontal bounds of the positions between two times. */
  Eigen::AlignedBox2d bounds(double t0, double t1) const;

 private:
  std::vector<double> times_;
  std::vector<Eigen::Vector3d> positions_;
  std::vector<Eigen::Quaterniond> rotations_;
};

}  // namespace simulation
}  // namespace pcl_hfl
