// SPDX-License-Identifier: BSD-3-Clause
#include <cmath>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/simulation/rosette_pattern.h>
#include <pcl_hfl/simulation/spinning_pattern.h>

namespace pcl_hfl {
namespace simulation {

namespace {
constexpr double kPi = 3.141592653589793;
constexpr double kDeg = kPi / 180.0;
}  // namespace

SpinningPattern::SpinningPattern(const Options& params) : params_(params) {
  if (params_.elevations_deg.empty()) throw InvalidInputError("SpinningPattern: no lasers");
  if (!(params_.rotation_hz > 0) || !(params_.column_period > 0) || !(params_.laser_period >= 0) ||
      params_.lasers_per_group < 1 || !(params_.fov_deg > 0 && params_.fov_deg <= 360))
    throw InvalidInputError("SpinningPattern: rates, group size and field of view must be positive");
  for (double e : params_.elevations_deg) {
    sin_el_.push_back(static_cast<float>(std::sin(e * kDeg)));
    cos_el_.push_back(static_cast<float>(std::cos(e * kDeg)));
  }
}

void SpinningPattern::generate(std::uint64_t /*frame*/, std::vector<Firing>& firings) const {
  firings.clear();
  const double period = getFramePeriod();
  const auto columns = static_cast<std::size_t>(std::llround(period / params_.column_period));
  const double half_window = 0.5 * params_.fov_deg * kDeg;
  const std::size_t lasers = sin_el_.size();
  for (std::size_t c = 0; c < columns; ++c)
    for (std::size_t l = 0; l < lasers; ++l) {
      const double t = c * params_.column_period + static_cast<double>(l / params_.lasers_per_group) * params_.laser_period;
      // Clockwise from the back: azimuth pi at t = 0, decreasing.
      double az = kPi - 2.0 * kPi * params_.rotation_hz * t;
      az -= 2.0 * kPi * std::floor((az + kPi) / (2.0 * kPi));  // wrap to [-pi, pi)
      if (params_.fov_deg < 360.0 && std::abs(az) > half_window) continue;
      Firing f;
      f.time = t;
      f.channel = static_cast<std::uint16_t>(l);
      f.direction = Eigen::Vector3f(cos_el_[l] * static_cast<float>(std::cos(az)),
                                    cos_el_[l] * static_cast<float>(std::sin(az)), sin_el_[l]);
      firings.push_back(f);
    }
}

RosettePattern::RosettePattern(const Options& params) : params_(params) {
  if (!(params_.pulse_rate > 0) || !(params_.frame_period > 0) || !(params_.half_fov_deg > 0 && params_.half_fov_deg < 89) ||
      params_.emitters < 1)
    throw InvalidInputError("RosettePattern: rates, emitters and field of view must be positive (fov below 89 deg)");
}

void RosettePattern::generate(std::uint64_t frame, std::vector<Firing>& firings) const {
  firings.clear();
  const auto n = static_cast<std::size_t>(std::llround(params_.pulse_rate * params_.frame_period));
  const double amplitude = 0.5 * params_.half_fov_deg * kDeg;
  const double w1 = 2.0 * kPi * params_.prism_hz_1, w2 = 2.0 * kPi * params_.prism_hz_2;
  const double t0 = static_cast<double>(frame) * params_.frame_period;
  firings.reserve(n);
  for (std::size_t k = 0; k < n; ++k) {
    const double local = static_cast<double>(k) / params_.pulse_rate, t = t0 + local;
    const int e = static_cast<int>(k % static_cast<std::size_t>(params_.emitters));
    const double phase = 2.0 * kPi * e / params_.emitters;
    const double yaw = amplitude * (std::cos(w1 * t + phase) + std::cos(w2 * t));
    const double pitch = amplitude * (std::sin(w1 * t + phase) + std::sin(w2 * t)) +
                         (e - 0.5 * (params_.emitters - 1)) * params_.emitter_spacing_deg * kDeg;
    Firing f;
    f.time = local;
    f.channel = static_cast<std::uint16_t>(e);
    f.direction = Eigen::Vector3f(static_cast<float>(std::cos(pitch) * std::cos(yaw)),
                                  static_cast<float>(std::cos(pitch) * std::sin(yaw)), static_cast<float>(std::sin(pitch)));
    firings.push_back(f);
  }
}

}  // namespace simulation
}  // namespace pcl_hfl
