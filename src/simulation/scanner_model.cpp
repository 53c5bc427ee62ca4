// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/scanner_model.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/simulation/rosette_pattern.h>
#include <pcl_hfl/simulation/spinning_pattern.h>

namespace pcl_hfl {
namespace simulation {

namespace {
SpinningPattern::Options vlp16() {
  SpinningPattern::Options p;
  p.name = "vlp16";
  p.elevations_deg = {-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15};  // Velodyne's firing order
  return p;
}

SpinningPattern::Options vlp32c() {
  SpinningPattern::Options p;
  p.name = "vlp32c";
  // The VLP-32C's non-uniform laser table (degrees), dense around the horizon; fired two at a time.
  p.elevations_deg = {-25.0,  -1.0,   -1.667, -15.639, -11.31, 0.0,    -0.667, -8.843, -7.254, 0.333, -0.333,
                      -6.148, -5.333, 1.333,  0.667,   -4.0,   -4.667, 1.667,  1.0,    -3.667, -3.333, 3.333,
                      2.333,  -2.667, -3.0,   7.0,     4.667,  -2.333, -2.0,   15.0,   10.333, -1.333};
  p.lasers_per_group = 2;
  return p;
}

/** The Ouster OS1-64 (Gen 1, as on MulRan's car): 64 rings spaced evenly over +-16.6 deg, all fired at once,
 *  1024 columns per 10 Hz turn. */
SpinningPattern::Options os1_64() {
  SpinningPattern::Options p;
  p.name = "os1_64";
  for (int l = 0; l < 64; ++l) p.elevations_deg.push_back(16.6 - 33.2 * l / 63.0);
  p.column_period = 0.1 / 1024;
  p.laser_period = 0.0;
  p.lasers_per_group = 64;
  return p;
}

/** Spin axis along the platform's x (the flight direction), the sensor's x pointing down. */
Eigen::Matrix3d lookingDown() { return Eigen::AngleAxisd(EIGEN_PI / 2, Eigen::Vector3d::UnitY()).toRotationMatrix(); }
}  // namespace

std::vector<std::string> ScannerModel::presetNames() {
  return {"vlp16", "vlp16_spinning", "vlp32c", "os1_64", "livox_avia", "aerial_vlp32c", "pushbroom"};
}

ScannerModel ScannerModel::preset(const std::string& name) {
  ScannerModel m;
  m.name = name;
  if (name == "vlp16") {
    m.pattern = std::make_shared<SpinningPattern>(vlp16());
    m.range_max = 100.0;
    m.range_noise = 0.02;
  } else if (name == "vlp16_spinning") {
    auto p = vlp16();
    p.name = "vlp16_spinning";
    m.pattern = std::make_shared<SpinningPattern>(p);
    m.range_max = 100.0;
    m.range_noise = 0.02;
    m.mount_rotation = Eigen::AngleAxisd(EIGEN_PI / 4, Eigen::Vector3d::UnitY()).toRotationMatrix();
    m.mount_spin_hz = 0.5;
  } else if (name == "vlp32c") {
    m.pattern = std::make_shared<SpinningPattern>(vlp32c());
    m.range_max = 200.0;
    m.range_noise = 0.02;
  } else if (name == "os1_64") {
    m.pattern = std::make_shared<SpinningPattern>(os1_64());
    m.range_min = 0.8;
    m.range_max = 120.0;
    m.range_noise = 0.03;  // the Gen-1 OS1's +-3 cm at short range
    m.divergence = 3.0e-3;
  } else if (name == "livox_avia") {
    RosettePattern::Options p;
    p.name = "livox_avia";
    m.pattern = std::make_shared<RosettePattern>(p);
    m.range_min = 1.0;
    m.range_max = 190.0;
    m.range_noise = 0.02;
    m.divergence = 4.0e-3;
    m.max_returns = 3;
  } else if (name == "aerial_vlp32c") {
    auto p = vlp32c();
    p.name = "aerial_vlp32c";
    m.pattern = std::make_shared<SpinningPattern>(p);
    m.range_max = 200.0;
    m.max_returns = 2;
    m.mount_rotation = lookingDown();
  } else if (name == "pushbroom") {
    SpinningPattern::Options p;
    p.name = "pushbroom";
    p.elevations_deg = {0.0};
    p.rotation_hz = 100.0;           // scan lines per second
    p.column_period = 1.0 / 300e3;   // 300 kHz pulse rate
    p.laser_period = 0.0;
    p.fov_deg = 80.0;                // +-40 degrees across track
    m.pattern = std::make_shared<SpinningPattern>(p);
    m.range_min = 2.0;
    m.range_max = 250.0;
    m.range_noise = 0.015;
    m.divergence = 0.5e-3;
    m.max_returns = 4;
    m.return_separation = 0.8;
    m.mount_rotation = lookingDown();
  } else {
    std::string names;
    for (const auto& n : presetNames()) names += (names.empty() ? "" : " | ") + n;
    throw InvalidInputError("unknown scanner '" + name + "' (" + names + ")");
  }
  return m;
}

}  // namespace simulation
}  // namespace pcl_hfl
