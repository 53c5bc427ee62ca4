// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/filters/preprocessing.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {

CoordinateSystem parseCoordinateSystem(const std::string& name) {
  if (name == "cartesian") return CoordinateSystem::Cartesian;
  if (name == "cylindrical") return CoordinateSystem::Cylindrical;
  throw InvalidInputError("unknown coordinate system '" + name + "' (expected cartesian or cylindrical)");
}

std::string toString(CoordinateSystem c) { return c == CoordinateSystem::Cartesian ? "cartesian" : "cylindrical"; }

NormalizationCentre parseNormalizationCentre(const std::string& name) {
  if (name == "bbox") return NormalizationCentre::BoundingBox;
  if (name == "sensor") return NormalizationCentre::Sensor;
  throw InvalidInputError("unknown normalization centre '" + name + "' (expected bbox or sensor)");
}

std::string toString(NormalizationCentre c) { return c == NormalizationCentre::Sensor ? "sensor" : "bbox"; }

NormalizationTransform normalizePoints(PointMatrix& points, NormalizationCentre centre, double crop_radius) {
  if (centre == NormalizationCentre::BoundingBox) return normalizeToUnitBox(points);
  if (points.rows() == 0) throw InvalidInputError("cannot normalize an empty cloud");
  if (!(crop_radius > 0.0) || !std::isfinite(crop_radius))
    throw InvalidInputError("normalization about the sensor needs a crop radius > 0 (crop_radius)");
  NormalizationTransform t;
  t.scale = static_cast<float>(1.0 / crop_radius);
  points *= t.scale;
  return t;
}

YawAlignment parseYawAlignment(const std::string& name) {
  if (name == "none") return YawAlignment::None;
  if (name == "principal_axis") return YawAlignment::PrincipalAxis;
  if (name == "centroid") return YawAlignment::Centroid;
  throw InvalidInputError("unknown yaw alignment '" + name + "' (expected none, principal_axis or centroid)");
}

std::string toString(YawAlignment a) {
  switch (a) {
    case YawAlignment::PrincipalAxis: return "principal_axis";
    case YawAlignment::Centroid: return "centroid";
    case YawAlignment::None: break;
  }
  return "none";
}

float alignYaw(PointMatrix& points, YawAlignment mode) {
  if (mode == YawAlignment::None || points.rows() == 0) return 0.0f;
  // Moments in double: a 100k-point cloud's sums lose the axis in float.
  const double n = double(points.rows());
  double mx = 0, my = 0;
  for (Eigen::Index i = 0; i < points.rows(); ++i) mx += points(i, 0), my += points(i, 1);
  mx /= n, my /= n;
  double heading = 0.0;
  if (mode == YawAlignment::Centroid) {
    if (mx == 0.0 && my == 0.0) return 0.0f;
    heading = std::atan2(my, mx);
  } else {
    double sxx = 0, sxy = 0, syy = 0;
    for (Eigen::Index i = 0; i < points.rows(); ++i) {
      const double dx = points(i, 0) - mx, dy = points(i, 1) - my;
      sxx += dx * dx, sxy += dx * dy, syy += dy * dy;
    }
    if (sxx == 0.0 && syy == 0.0) return 0.0f;
    heading = 0.5 * std::atan2(2.0 * sxy, sxx - syy);  // the major axis of the 2x2 covariance
    const double ux = std::cos(heading), uy = std::sin(heading);
    double m3 = 0;
    for (Eigen::Index i = 0; i < points.rows(); ++i) {
      const double t = (points(i, 0) - mx) * ux + (points(i, 1) - my) * uy;
      m3 += t * t * t;
    }
    if (m3 < 0.0) heading += heading > 0.0 ? -M_PI : M_PI;
  }
  const double c = std::cos(heading), s = std::sin(heading);
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const double x = points(i, 0), y = points(i, 1);
    points(i, 0) = static_cast<float>(c * x + s * y);
    points(i, 1) = static_cast<float>(-s * x + c * y);
  }
  return static_cast<float>(heading);
}

NormalizationTransform unitBoxTransform(const PointMatrix& points) {
  if (points.rows() == 0) throw InvalidInputError("cannot normalize an empty cloud");
  // float32 throughout, in the order of the official Normalize(): centre, then one scalar scale.
  const Eigen::RowVector3f lo = points.colwise().minCoeff();
  const Eigen::RowVector3f hi = points.colwise().maxCoeff();
  const Eigen::RowVector3f centre = (lo + hi) * 0.5f;
  const float box = (hi - lo).maxCoeff() + 1e-6f;
  NormalizationTransform t;
  t.centre = centre.transpose();
  t.scale = 2.0f / box;
  return t;
}

NormalizationTransform normalizeToUnitBox(PointMatrix& points) {
  const NormalizationTransform t = unitBoxTransform(points);
  for (Eigen::Index i = 0; i < points.rows(); ++i)
    for (int a = 0; a < 3; ++a) points(i, a) = t.forward(points(i, a), a);
  return t;
}

PointMatrix maskUnitBox(const PointMatrix& points, bool cylindrical_mask) {
  PointMatrix out(points.rows(), 3);
  Eigen::Index m = 0;
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const float x = points(i, 0), y = points(i, 1), z = points(i, 2);
    if (!(std::abs(x) <= 1.0f && std::abs(y) <= 1.0f && std::abs(z) <= 1.0f)) continue;
    if (cylindrical_mask && !(std::sqrt(x * x + y * y) <= 1.0f)) continue;
    out.row(m++) = points.row(i);
  }
  out.conservativeResize(m, 3);
  return out;
}

namespace {
// numpy.interp on the two-point table [x0, x1] -> [-1, 1], in float64 as the official code does it.
double interpUnit(double x, double x0, double x1) {
  if (x <= x0) return -1.0;
  if (x >= x1) return 1.0;
  const double slope = (1.0 - (-1.0)) / (x1 - x0);
  return slope * (x - x0) + (-1.0);
}
float clampUnit(float v) { return v < -1.0f ? -1.0f : (v > 1.0f ? 1.0f : v); }
}  // namespace

void cartesianToCylindrical(const float in[3], float out[3]) {
  const float phi = std::atan2(in[1], in[0]);
  const float rho = std::sqrt(in[0] * in[0] + in[1] * in[1]);
  out[0] = clampUnit(static_cast<float>(interpUnit(rho, 0.0, 1.0)));
  out[1] = clampUnit(static_cast<float>(interpUnit(phi, -M_PI, M_PI)));
  out[2] = clampUnit(in[2]);
}

void cylindricalToCartesian(const float in[3], float out[3]) {
  const double rho = (static_cast<double>(in[0]) + 1.0) * 0.5;
  const double phi = (static_cast<double>(in[1]) + 1.0) * M_PI - M_PI;
  out[0] = static_cast<float>(rho * std::cos(phi));
  out[1] = static_cast<float>(rho * std::sin(phi));
  out[2] = in[2];
}

void cropHorizontal(PointMatrix& points, double radius) {
  if (radius <= 0.0) return;
  const double r2 = radius * radius;
  Eigen::Index kept = 0;
  for (Eigen::Index i = 0; i < points.rows(); ++i)
    if (double(points(i, 0)) * points(i, 0) + double(points(i, 1)) * points(i, 1) <= r2) points.row(kept++) = points.row(i);
  points.conservativeResize(kept, 3);
}

void cropHeightBand(PointMatrix& points, double band) {
  if (band <= 0.0 || points.rows() == 0) return;
  std::vector<float> z(static_cast<std::size_t>(points.rows()));
  for (Eigen::Index i = 0; i < points.rows(); ++i) z[static_cast<std::size_t>(i)] = points(i, 2);
  const double pos = 0.01 * static_cast<double>(z.size() - 1);
  const auto lo = static_cast<std::size_t>(pos);
  std::nth_element(z.begin(), z.begin() + static_cast<std::ptrdiff_t>(lo), z.end());
  const double z_lo = z[lo];
  const double z_hi = lo + 1 < z.size() ? *std::min_element(z.begin() + static_cast<std::ptrdiff_t>(lo) + 1, z.end()) : z_lo;
  const double top = z_lo + (pos - static_cast<double>(lo)) * (z_hi - z_lo) + band;
  Eigen::Index kept = 0;
  for (Eigen::Index i = 0; i < points.rows(); ++i)
    if (double(points(i, 2)) <= top) points.row(kept++) = points.row(i);
  points.conservativeResize(kept, 3);
}

PointMatrix preparePoints(const PointMatrixView& raw, const PreprocessingOptions& options, PreprocessingStats* stats) {
  if (raw.rows() == 0) throw InvalidInputError("empty cloud");
  if (!raw.allFinite()) throw InvalidInputError("cloud contains NaN or Inf coordinates");
  PointMatrix points = raw;
  cropHorizontal(points, options.crop_radius);
  if (points.rows() == 0)
    throw InvalidInputError("no point lies within the crop radius of " + std::to_string(options.crop_radius) + " m");
  cropHeightBand(points, options.height_band);  // keeps at least the lowest point
  const Eigen::Index num_cropped = raw.rows() - points.rows();
  const float yaw = alignYaw(points, options.yaw_alignment);
  NormalizationTransform transform;
  if (options.normalize) transform = normalizePoints(points, options.normalization_centre, options.crop_radius);
  transform.yaw = yaw;
  const bool cylindrical = options.coordinates == CoordinateSystem::Cylindrical;
  PointMatrix kept = maskUnitBox(points, cylindrical);
  if (stats) {
    stats->transform = transform;
    stats->num_input = static_cast<std::size_t>(raw.rows());
    stats->num_cropped = static_cast<std::size_t>(num_cropped);
    stats->num_masked_out = static_cast<std::size_t>(points.rows() - kept.rows());
    stats->prepared_extent = kept.rows() ? double(kept.leftCols<3>().cwiseAbs().maxCoeff()) : 0.0;
  }
  if (kept.rows() == 0)
    throw InvalidInputError("no point lies inside the unit cube after preprocessing" +
                            std::string(options.normalize ? "" : " (the model expects points already in [-1,1]; "
                                                                 "enable normalization?)"));
  if (cylindrical)
    for (Eigen::Index i = 0; i < kept.rows(); ++i) {
      const float in[3] = {kept(i, 0), kept(i, 1), kept(i, 2)};
      float out[3];
      cartesianToCylindrical(in, out);
      kept.row(i) << out[0], out[1], out[2];
    }
  return kept;
}

}  // namespace pcl_hfl
