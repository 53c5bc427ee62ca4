// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// A synthetic world of ground, walls, poles and boxes, scanned from any pose: the registration and loop-closure
// tests' scans of one place seen twice.
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Geometry>

#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl_test {

constexpr double kPi = 3.14159265358979323846;

inline Eigen::Matrix4d planar(double yaw_deg, double x, double y, double z = 0.0) {
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  t.topLeftCorner<3, 3>() = Eigen::AngleAxisd(yaw_deg * kPi / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  t.topRightCorner<3, 1>() << x, y, z;
  return t;
}

/** A world of ground, walls, poles and boxes (layout from `seed`), sampled as a scan taken at `world_T_sensor`:
 *  the surfaces within `range` m of the sensor (and within its forward field of view when fov_deg < 360), in the
 *  sensor frame, with Gaussian noise. Each call samples afresh (`sample_seed`), as two real scans would. */
inline pcl_hfl::PointMatrix scan(unsigned seed, const Eigen::Matrix4d& world_T_sensor, unsigned sample_seed, double range = 35.0,
                 double fov_deg = 360.0, double noise = 0.02) {
  std::mt19937 layout(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  struct Wall { Eigen::Vector2d a, b; double h; };
  std::vector<Wall> walls;
  for (int i = 0; i < 10; ++i) {
    const Eigen::Vector2d a(u(layout) * 80 - 40, u(layout) * 80 - 40);
    const double ang = u(layout) * 2 * kPi, len = 4 + 14 * u(layout);
    walls.push_back({a, a + len * Eigen::Vector2d(std::cos(ang), std::sin(ang)), 2 + 6 * u(layout)});
  }
  std::vector<Eigen::Vector3d> poles;  // x, y, radius
  for (int i = 0; i < 14; ++i) poles.emplace_back(u(layout) * 80 - 40, u(layout) * 80 - 40, 0.15 + 0.3 * u(layout));

  std::mt19937 rng(sample_seed);
  std::normal_distribution<double> gauss(0.0, noise);
  const Eigen::Matrix4d sensor_T_world = world_T_sensor.inverse();
  const Eigen::Vector2d centre = world_T_sensor.topRightCorner<2, 1>();
  std::vector<Eigen::Vector3f> out;
  const auto keep = [&](const Eigen::Vector3d& w) {
    if ((w.head<2>() - centre).norm() > range) return;
    Eigen::Vector3d s = sensor_T_world.topLeftCorner<3, 3>() * w + sensor_T_world.topRightCorner<3, 1>();
    if (fov_deg < 360.0 && std::abs(std::atan2(s.y(), s.x())) > fov_deg * kPi / 360) return;
    s += Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
    out.push_back(s.cast<float>());
  };
  for (int i = 0; i < 9000; ++i)  // ground, slightly undulating
    keep({centre.x() + (u(rng) * 2 - 1) * range, centre.y() + (u(rng) * 2 - 1) * range, 0.0});
  for (const Wall& w : walls)
    for (int i = 0; i < 900; ++i) {
      const Eigen::Vector2d p = w.a + u(rng) * (w.b - w.a);
      keep({p.x(), p.y(), u(rng) * w.h});
    }
  for (const Eigen::Vector3d& p : poles)
    for (int i = 0; i < 150; ++i) {
      const double a = u(rng) * 2 * kPi;
      keep({p.x() + p.z() * std::cos(a), p.y() + p.z() * std::sin(a), u(rng) * 5});
    }
  pcl_hfl::PointMatrix m(static_cast<Eigen::Index>(out.size()), 3);
  for (std::size_t i = 0; i < out.size(); ++i) m.row(static_cast<Eigen::Index>(i)) = out[i].transpose();
  return m;
}

}  // namespace pcl_hfl_test
