// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/trajectory.h>

#include <algorithm>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace simulation {

void Trajectory::addPose(double time, const Eigen::Isometry3d& pose) {
  if (!times_.empty() && !(time > times_.back())) throw InvalidInputError("Trajectory: times must increase");
  times_.push_back(time);
  positions_.push_back(pose.translation());
  Eigen::Quaterniond q(pose.rotation());
  if (!rotations_.empty() && q.dot(rotations_.back()) < 0) q.coeffs() = -q.coeffs();  // shortest arcs
  rotations_.push_back(q.normalized());
}

Eigen::Isometry3d Trajectory::poseAt(double time) const {
  if (times_.empty()) throw InvalidInputError("Trajectory::poseAt on an empty trajectory");
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  if (time <= times_.front() || times_.size() == 1) {
    pose.linear() = rotations_.front().toRotationMatrix();
    pose.translation() = positions_.front();
    return pose;
  }
  if (time >= times_.back()) {
    pose.linear() = rotations_.back().toRotationMatrix();
    pose.translation() = positions_.back();
    return pose;
  }
  const auto hi = static_cast<std::size_t>(std::upper_bound(times_.begin(), times_.end(), time) - times_.begin());
  const std::size_t lo = hi - 1;
  const double a = (time - times_[lo]) / (times_[hi] - times_[lo]);
  pose.linear() = rotations_[lo].slerp(a, rotations_[hi]).toRotationMatrix();
  pose.translation() = (1.0 - a) * positions_[lo] + a * positions_[hi];
  return pose;
}

double Trajectory::length() const {
  double len = 0.0;
  for (std::size_t i = 1; i < positions_.size(); ++i) len += (positions_[i] - positions_[i - 1]).norm();
  return len;
}

Eigen::AlignedBox2d Trajectory::bounds(double t0, double t1) const {
  Eigen::AlignedBox2d box;
  box.extend(poseAt(t0).translation().head<2>());
  box.extend(poseAt(t1).translation().head<2>());
  const auto b = std::lower_bound(times_.begin(), times_.end(), t0) - times_.begin();
  const auto e = std::upper_bound(times_.begin(), times_.end(), t1) - times_.begin();
  for (auto i = b; i < e; ++i) box.extend(positions_[static_cast<std::size_t>(i)].head<2>());
  return box;
}

}  // namespace simulation
}  // namespace pcl_hfl
