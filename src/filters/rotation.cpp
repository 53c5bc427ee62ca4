// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/filters/rotation.h>

#include <cmath>
#include <random>

namespace pcl_hfl {

void rotateAboutZ(PointMatrix& p, double theta) {
  // expm of theta*[[0,-1,0],[1,0,0],[0,0,0]] = [[c,-s,0],[s,c,0],[0,0,1]]; row vectors times R.
  const float c = static_cast<float>(std::cos(theta)), s = static_cast<float>(std::sin(theta));
  for (Eigen::Index i = 0; i < p.rows(); ++i) {
    const float x = p(i, 0), y = p(i, 1);
    p(i, 0) = x * c + y * s;
    p(i, 1) = -x * s + y * c;
  }
}

std::vector<double> seededYaws(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> yaw(-M_PI, M_PI);
  std::vector<double> yaws(n);
  for (auto& y : yaws) y = yaw(rng);
  return yaws;
}

}  // namespace pcl_hfl
