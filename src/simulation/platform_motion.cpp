// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/platform_motion.h>

#include <algorithm>
#include <cmath>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/simulation/random.h>

namespace pcl_hfl {
namespace simulation {

namespace {
constexpr double kTwoPi = 6.283185307179586;
constexpr double kDeg = kTwoPi / 360.0;

Eigen::Isometry3d makePose(const Eigen::Vector3d& position, double yaw, double pitch, double roll) {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                   Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
                      .toRotationMatrix();
  pose.translation() = position;
  return pose;
}

/** A polyline with its cumulative arc lengths, for O(log n) lookups along it. */
class ArcPolyline {
 public:
  explicit ArcPolyline(std::vector<Eigen::Vector2d> points) : points_(std::move(points)), arc_(points_.size(), 0.0) {
    for (std::size_t i = 1; i < points_.size(); ++i) arc_[i] = arc_[i - 1] + (points_[i] - points_[i - 1]).norm();
  }
  double length() const { return arc_.empty() ? 0.0 : arc_.back(); }
  Eigen::Vector2d at(double s) const {
    if (points_.size() == 1) return points_.front();
    s = std::clamp(s, 0.0, length());
    const auto hi = std::min<std::size_t>(
        points_.size() - 1, static_cast<std::size_t>(std::upper_bound(arc_.begin(), arc_.end(), s) - arc_.begin()));
    const std::size_t lo = hi - 1;
    const double seg = arc_[hi] - arc_[lo];
    return seg > 0 ? points_[lo] + (points_[hi] - points_[lo]) * ((s - arc_[lo]) / seg) : points_[lo];
  }

 private:
  std::vector<Eigen::Vector2d> points_;
  std::vector<double> arc_;
};

/** The route resampled every metre and smoothed over +-radius (rounds corners the way people and cars take them). */
ArcPolyline smoothRoute(const std::vector<Eigen::Vector2d>& route, double radius) {
  const ArcPolyline p(route);
  const double total = p.length();
  const int n = static_cast<int>(std::floor(total));
  std::vector<Eigen::Vector2d> raw;
  for (int i = 0; i <= n; ++i) raw.push_back(p.at(static_cast<double>(i)));
  if (static_cast<double>(n) < total) raw.push_back(p.at(total));
  const int w = std::max(0, static_cast<int>(std::round(radius)));
  std::vector<Eigen::Vector2d> out(raw.size());
  for (int i = 0; i < static_cast<int>(raw.size()); ++i) {
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    int count = 0;
    for (int k = std::max(0, i - w); k <= std::min(static_cast<int>(raw.size()) - 1, i + w); ++k, ++count) sum += raw[k];
    out[i] = sum / count;
  }
  return ArcPolyline(out);
}
}  // namespace

std::string toString(Platform platform) {
  switch (platform) {
    case Platform::kHandheld: return "handheld";
    case Platform::kBackpack: return "backpack";
    case Platform::kVehicle: return "vehicle";
    case Platform::kDrone: return "drone";
  }
  return "?";
}

Platform parsePlatform(const std::string& name) {
  for (auto p : {Platform::kHandheld, Platform::kBackpack, Platform::kVehicle, Platform::kDrone})
    if (name == toString(p)) return p;
  throw InvalidInputError("unknown platform '" + name + "' (handheld | backpack | vehicle | drone)");
}

PlatformMotion PlatformMotion::preset(Platform platform) {
  PlatformMotion m;
  m.platform = platform;
  switch (platform) {
    case Platform::kHandheld: break;
    case Platform::kBackpack:
      m.height = 2.0; m.bob = 0.025; m.sway_deg = 1.5; m.lateral = 0.3; break;
    case Platform::kVehicle:
      m.speed = 8.0; m.height = 2.0; m.bob = 0.01; m.step_hz = 1.3; m.sway_deg = 0.3; m.lateral = 2.2;
      m.corner_radius = 8.0; break;
    case Platform::kDrone:
      m.speed = 8.0; m.height = 60.0; m.bob = 0.1; m.step_hz = 0.3; m.sway_deg = 1.0; m.lateral = 0.5;
      m.corner_radius = 10.0; m.sample_hz = 50.0; break;
  }
  return m;
}

Trajectory followRoute(const World& world, const std::vector<Eigen::Vector2d>& route, const PlatformMotion& motion,
                       std::uint64_t key) {
  if (route.size() < 2 || ArcPolyline(route).length() < 2.0)
    throw InvalidInputError("followRoute: the route is shorter than 2 m");
  if (!(motion.speed > 0) || !(motion.sample_hz > 0)) throw InvalidInputError("followRoute: speed and rate must be positive");
  const ArcPolyline smooth = smoothRoute(route, motion.corner_radius);
  const double total = smooth.length();
  Random rng(key);
  const std::uint64_t speed_noise = rng.next(), wander = rng.next(), sway_yaw = rng.next(), sway_tilt = rng.next();
  const bool walker = motion.platform == Platform::kHandheld || motion.platform == Platform::kBackpack;
  const double dt = 1.0 / motion.sample_hz;
  Trajectory traj;
  double s = 0.0;
  for (double t = 0.0;; t += dt) {
    const Eigen::Vector2d a = smooth.at(std::max(0.0, s - 1.0)), b = smooth.at(std::min(total, s + 1.0));
    const Eigen::Vector2d tangent = (b - a).normalized(), normal(-tangent.y(), tangent.x());
    const double offset = walker ? motion.lateral * fractalNoise(wander, t / 8.0, 0.5, 2) : -motion.lateral;
    const Eigen::Vector2d xy = smooth.at(s) + offset * normal;
    const double ground = world.getTerrain().getHeight(xy.x(), xy.y());
    const double z = ground + motion.height + motion.bob * std::sin(kTwoPi * motion.step_hz * t);
    const double yaw = std::atan2(tangent.y(), tangent.x()) +
                       motion.sway_deg * kDeg * (walker ? std::sin(kTwoPi * 0.5 * motion.step_hz * t) : 0.0) +
                       0.5 * motion.sway_deg * kDeg * fractalNoise(sway_yaw, t / 2.0, 0.5, 2);
    // Vehicles pitch with the road; walkers keep the sensor roughly level and sway.
    const Eigen::Vector3d n = world.getTerrain().getNormal(xy.x(), xy.y());
    const double slope = -(n.x() * tangent.x() + n.y() * tangent.y()) / n.z();
    const double pitch = (walker ? 0.0 : -std::atan(slope)) + motion.sway_deg * kDeg * fractalNoise(sway_tilt, t / 1.5, 0.5, 2);
    const double roll = motion.sway_deg * kDeg * fractalNoise(sway_tilt, t / 1.5, 7.5, 2);
    traj.addPose(t, makePose(Eigen::Vector3d(xy.x(), xy.y(), z), yaw, pitch, roll));
    if (s >= total) break;
    s = std::min(total, s + motion.speed * (1.0 + 0.08 * fractalNoise(speed_noise, t / 15.0, 0.5, 2)) * dt);
  }
  return traj;
}

LawnmowerSurvey flyLawnmower(const World& world, const Eigen::AlignedBox2d& area, double spacing,
                             const PlatformMotion& motion, std::uint64_t key) {
  if (!(spacing > 0) || area.isEmpty()) throw InvalidInputError("flyLawnmower: need a positive spacing and an area");
  LawnmowerSurvey survey;
  std::vector<Eigen::Vector2d> route;
  const int lines = std::max(1, static_cast<int>(std::ceil(area.sizes().y() / spacing - 1e-9)) + 1);
  const double step = lines > 1 ? area.sizes().y() / (lines - 1) : 0.0;
  for (int l = 0; l < lines; ++l) {
    const double y = area.min().y() + l * step;
    Eigen::Vector2d a(area.min().x(), y), b(area.max().x(), y);
    if (l % 2) std::swap(a, b);
    survey.lines.emplace_back(a, b);
    route.push_back(a);
    route.push_back(b);
  }
  // Ground-level route, then lifted: the drone holds its height over the highest surface within 40 m.
  PlatformMotion level = motion;
  level.height = 0.0;
  level.lateral = 0.0;
  const Trajectory flat = followRoute(world, route, level, key);
  Random rng(key, 7);
  const std::uint64_t attitude = rng.next();
  std::vector<double> top(flat.size(), -1e30);
  for (std::size_t i = 0; i < flat.size(); ++i) {
    const Eigen::Vector3d& p = flat.getPositions()[i];
    for (double dx = -40; dx <= 40; dx += 10)
      for (double dy = -40; dy <= 40; dy += 10) top[i] = std::max(top[i], world.getSurfaceTop(p.x() + dx, p.y() + dy));
  }
  // Smooth the height over +-3 s so the drone climbs and descends gently.
  const auto w = static_cast<std::ptrdiff_t>(3.0 * motion.sample_hz);
  for (std::size_t i = 0; i < flat.size(); ++i) {
    const std::ptrdiff_t lo = std::max<std::ptrdiff_t>(0, static_cast<std::ptrdiff_t>(i) - w);
    const std::ptrdiff_t hi = std::min<std::ptrdiff_t>(static_cast<std::ptrdiff_t>(flat.size()) - 1, static_cast<std::ptrdiff_t>(i) + w);
    double sum = 0.0;
    for (std::ptrdiff_t k = lo; k <= hi; ++k) sum += top[static_cast<std::size_t>(k)];
    const double t = flat.getTimes()[i];
    const Eigen::Isometry3d pose = flat.poseAt(t);
    const Eigen::Vector3d& p = flat.getPositions()[i];
    const double yaw = std::atan2(pose.linear()(1, 0), pose.linear()(0, 0));
    const double pitch = motion.sway_deg * kDeg * fractalNoise(attitude, t / 3.0, 0.5, 2);
    const double roll = motion.sway_deg * kDeg * fractalNoise(attitude, t / 3.0, 9.5, 2);
    survey.trajectory.addPose(t, makePose(Eigen::Vector3d(p.x(), p.y(), sum / (hi - lo + 1) + motion.height), yaw, pitch, roll));
  }
  return survey;
}

}  // namespace simulation
}  // namespace pcl_hfl
