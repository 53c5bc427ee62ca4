// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/training/augmentation.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/filters/preprocessing.h>

namespace pcl_hfl {
namespace training {

PointMatrix Augmenter::sample(const PointMatrix& raw, bool cylindrical_mask) {
  if (raw.rows() == 0) throw InvalidInputError("cannot augment an empty cloud");
  const auto& o = options_;
  PointMatrix p = raw;
  if (o.normalize) normalizePoints(p, o.normalization_centre, o.crop_radius);
  if (o.mode > 0) {
    std::normal_distribution<float> normal(0.0f, 1.0f);
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    const float sigma = static_cast<float>(o.jitter_sigma), clip = static_cast<float>(o.jitter_clip);
    for (Eigen::Index i = 0; i < p.rows(); ++i)
      for (int k = 0; k < 3; ++k) p(i, k) += std::clamp(sigma * normal(rng_), -clip, clip);
    // RemoveRandomPoints: a random subset of r*N points is moved to the origin (not removed).
    const auto n_remove = static_cast<Eigen::Index>(unit(rng_) * o.remove_max_fraction * p.rows());
    if (n_remove > 0) {
      std::vector<Eigen::Index> idx(static_cast<std::size_t>(p.rows()));
      for (Eigen::Index i = 0; i < p.rows(); ++i) idx[i] = i;
      for (Eigen::Index k = 0; k < n_remove; ++k) {
        std::swap(idx[k], idx[std::uniform_int_distribution<Eigen::Index>(k, p.rows() - 1)(rng_)]);
        p.row(idx[k]).setZero();
      }
    }
    if (o.mode >= 2 && o.rotation_deg > 0.0) {
      const double max = o.rotation_deg * M_PI / 180.0;
      rotateAboutZ(p, std::uniform_real_distribution<double>(-max, max)(rng_));
    }
    Eigen::RowVector3f t;
    for (int k = 0; k < 3; ++k) t[k] = static_cast<float>(o.translation_sigma) * normal(rng_);
    p.rowwise() += t;
    if (unit(rng_) < o.block_probability) {
      // An axis-aligned xy rectangle of area U(scale)*bbox area and aspect ratio U(ratio) (height along y =
      // sqrt(area*ratio)), placed uniformly inside the xy bbox; points strictly inside go to the origin.
      const Eigen::RowVector3f lo = p.colwise().minCoeff(), hi = p.colwise().maxCoeff();
      const double sx = hi[0] - lo[0], sy = hi[1] - lo[1];
      const double area = sx * sy * std::uniform_real_distribution<double>(o.block_scale_min, o.block_scale_max)(rng_);
      const double ratio = std::uniform_real_distribution<double>(o.block_ratio_min, o.block_ratio_max)(rng_);
      const double bh = std::sqrt(area * ratio), bw = std::sqrt(area / ratio);
      const double x0 = lo[0] + unit(rng_) * (sx - bw), y0 = lo[1] + unit(rng_) * (sy - bh);
      for (Eigen::Index i = 0; i < p.rows(); ++i)
        if (p(i, 0) > x0 && p(i, 0) < x0 + bw && p(i, 1) > y0 && p(i, 1) < y0 + bh) p.row(i).setZero();
    }
  }
  PointMatrix out = maskUnitBox(p, cylindrical_mask);
  if (out.rows() == 0) throw InvalidInputError("no point of the augmented cloud lies inside the unit box");
  return out;
}

void Augmenter::batch(std::vector<PointMatrix>& clouds) {
  const auto& o = options_;
  if (o.set_mode <= 0) return;
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  if (o.set_mode == 1 && o.set_rotation_deg > 0.0) {
    const double max = o.set_rotation_deg * M_PI / 180.0;
    const double theta = std::uniform_real_distribution<double>(-max, max)(rng_);
    for (auto& c : clouds) rotateAboutZ(c, theta);
  }
  // RandomFlip([0.25, 0.25, 0]): one draw; r <= 0.25 negates x, r <= 0.5 negates y.
  const double r = unit(rng_);
  const int axis = r <= o.flip_x ? 0 : (r <= o.flip_x + o.flip_y ? 1 : -1);
  if (axis >= 0)
    for (auto& c : clouds) c.col(axis) = -c.col(axis);
}

std::string Augmenter::getState() const {
  std::ostringstream out;
  out << rng_;
  return out.str();
}

void Augmenter::setState(const std::string& state) {
  std::istringstream in(state);
  in >> rng_;
  if (!in) throw InvalidInputError("invalid augmentation state");
}

}  // namespace training
}  // namespace pcl_hfl
