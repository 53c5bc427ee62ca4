// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file scanner_model.h A lidar as the simulator sees it: a firing pattern plus the physics of each pulse (range
 *  limits, range noise, dropouts, beam divergence, multiple returns through foliage) and how it is mounted on its
 *  platform. The named presets are the sensors of the real datasets we imitate. */
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <pcl_hfl/simulation/scan_pattern.h>

namespace pcl_hfl {
namespace simulation {

struct ScannerModel {
  std::string name;
  ScanPattern::ConstPtr pattern;
  double range_min = 0.5;          ///< metres; closer returns are discarded (the operator, the vehicle)
  double range_max = 100.0;        ///< metres, for a target of reference_reflectivity at normal incidence
  double reference_reflectivity = 0.8;
  double range_noise = 0.02;       ///< standard deviation of the range error, metres
  double dropout = 0.01;           ///< probability that a pulse returns nothing at all
  double divergence = 3.0e-3;      ///< full beam divergence, radians (each pulse samples a direction in the cone)
  int max_returns = 2;             ///< returns recorded per pulse (1 = strongest-only sensor)
  double return_separation = 1.5;  ///< metres two returns of one pulse must be apart to be told apart
  double continue_probability = 0.55;  ///< after a partial (foliage) return, chance the rest of the beam goes on
  /** Sensor-to-platform rotation (columns: the sensor axes in the platform frame) and offset. */
  Eigen::Matrix3d mount_rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d mount_offset = Eigen::Vector3d::Zero();
  /** Turns per second of the whole mount about the platform's z axis (0: fixed). CSIRO's handheld payloads, which
   *  recorded Wild-Places, spin a tilted VLP-16 this way so that it sweeps the canopy overhead as well. */
  double mount_spin_hz = 0.0;

  /** Names accepted by preset(). */
  static std::vector<std::string> presetNames();
  /** "vlp16", "vlp32c", "livox_avia" (ground, upright), "vlp16_spinning" (tilted 45 degrees and turned at 0.5 Hz
   *  about the vertical, the Wild-Places payload), "aerial_vlp32c" and "pushbroom" (spin axis along the platform's
   *  x, looking down). \throws InvalidInputError for other names. */
  static ScannerModel preset(const std::string& name);
};

}  // namespace simulation
}  // namespace pcl_hfl
