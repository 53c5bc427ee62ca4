// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file rosette_pattern.h A forward-looking solid-state lidar with a non-repetitive rosette (Livox Avia-like): two
 *  counter-rotating prisms deflect each emitter by the sum of two circular motions, so coverage of the field of view
 *  keeps growing with integration time and no two frames fire the same directions. */
#include <pcl_hfl/simulation/scan_pattern.h>

namespace pcl_hfl {
namespace simulation {

class RosettePattern : public ScanPattern {
 public:
  struct Options {
    std::string name = "rosette";
    double pulse_rate = 240000.0;      ///< pulses per second, all emitters together
    double frame_period = 0.1;         ///< seconds per output frame
    double half_fov_deg = 35.0;        ///< maximum deflection from +x
    double prism_hz_1 = 117.31;        ///< first prism (incommensurate with the second)
    double prism_hz_2 = -61.73;        ///< second prism, counter-rotating
    int emitters = 6;                  ///< lasers, fired in turn
    double emitter_spacing_deg = 1.2;  ///< vertical offset between emitters
  };

  /** \throws InvalidInputError for non-positive rates or field of view. */
  explicit RosettePattern(const Options& params);

  std::string getName() const override { return params_.name; }
  double getFramePeriod() const override { return params_.frame_period; }
  int getChannels() const override { return params_.emitters; }
  void generate(std::uint64_t frame, std::vector<Firing>& firings) const override;
  const Options& getOptions() const { return params_; }

 private:
  Options params_;
};

}  // namespace simulation
}  // namespace pcl_hfl
