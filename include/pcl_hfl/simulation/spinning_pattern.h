// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file spinning_pattern.h A rotating head with a column of lasers (VLP-16, VLP-32C), or with a single laser and
 *  an azimuth window (a pushbroom line scanner): lasers fire in a fixed order every column period while the head
 *  turns clockwise seen from above, starting from the back (-x), as Velodyne sensors do. */
#include <pcl_hfl/simulation/scan_pattern.h>

namespace pcl_hfl {
namespace simulation {

class SpinningPattern : public ScanPattern {
 public:
  struct Options {
    std::string name = "spinning";
    std::vector<double> elevations_deg;  ///< per laser, in firing order
    double rotation_hz = 10.0;           ///< revolutions per second (one frame per revolution)
    double column_period = 55.296e-6;    ///< seconds between firings of the same laser
    double laser_period = 2.304e-6;      ///< seconds between successive firing groups within a column
    int lasers_per_group = 1;            ///< lasers fired at once
    double fov_deg = 360.0;              ///< azimuth span fired, centred on +x (360: all round)
  };

  /** \throws InvalidInputError for an empty laser table or non-positive rates. */
  explicit SpinningPattern(const Options& params);

  std::string getName() const override { return params_.name; }
  double getFramePeriod() const override { return 1.0 / params_.rotation_hz; }
  int getChannels() const override { return static_cast<int>(params_.elevations_deg.size()); }
  void generate(std::uint64_t frame, std::vector<Firing>& firings) const override;
  const Options& getOptions() const { return params_; }

 private:
  Options params_;
  std::vector<float> sin_el_, cos_el_;
};

}  // namespace simulation
}  // namespace pcl_hfl
