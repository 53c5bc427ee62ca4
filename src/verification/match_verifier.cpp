// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/verification/match_verifier.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <tuple>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <flann/flann.hpp>
#include <pcl/filters/voxel_grid.h>
// Instantiated from PCL's impl header instead of linked from libpcl_filters (docs/architecture.md, "Start-up cost").
#include <pcl/filters/impl/voxel_grid.hpp>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/gicp.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/transformation_estimation_2D.h>
#include <pcl/search/kdtree.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {

namespace {

using Point = pcl::PointXYZ;
using Cloud = pcl::PointCloud<Point>;
using Covariances = pcl::GeneralizedIterativeClosestPoint<Point, Point>::MatricesVector;

/** Exposes GICP's iteration count: PCL reports convergence also when the cap stopped it. */
class Gicp : public pcl::GeneralizedIterativeClosestPoint<Point, Point> {
 public:
  int iters() const { return nr_iterations_; }
};

constexpr double kPi = 3.14159265358979323846;
constexpr std::size_t kMinFinePoints = 10;
// A BEV cell counts as structure (wall, trunk, pole, car) when its points span at least this height; ground and
// its noise do not, so the yaw search is not dominated by the road surface that every place shares.
constexpr float kMinStructureExtent = 0.5f;
// Points whose surface normal is this close to vertical (|n_z| above it: ground, roofs, car tops) are left out of
// the fitness: flat ground fits flat ground anywhere, so counting it would verify unrelated places.
constexpr float kMaxStructureNormalZ = 0.7f;
// Structure points at least this far above the lowest point of their BEV cell are off the ground.
constexpr float kGroundClearance = 0.3f;
// Vertical extents above this weigh the same: a tall facade should not outvote many small structures.
constexpr float kMaxStructureExtent = 4.0f;

/** The parameters that shape a prepared cloud, compared when it is used. */
auto shapingKey(const MatchVerifier::Options& p) {
  return std::make_tuple(p.voxel_size, p.coarse_voxel_size, p.max_points, p.max_coarse_points,
                         p.covariance_neighbours, p.bev_cell, p.bev_range);
}
using ShapingKey = decltype(shapingKey(MatchVerifier::Options()));

/** PCL's KdTreeFLANN wraps every single-point query in a FLANN batch search with its own OpenMP region: ~5 us per
 *  query here against ~1 us for FLANN's single-point search. Registration is nearly all single-point queries, so
 *  this search keeps PCL's interface (GICP and ICP call it through pcl::search::KdTree) and answers k-nearest
 *  queries from its own FLANN index with the same (exact) results; other queries go to the base class. */
class FastKdTree : public pcl::search::KdTree<Point> {
 public:
  using Ptr = std::shared_ptr<FastKdTree>;
  using pcl::search::KdTree<Point>::nearestKSearch;

  void setInputCloud(const PointCloudConstPtr& cloud, const IndicesConstPtr& indices = IndicesConstPtr()) override {
    pcl::search::KdTree<Point>::setInputCloud(cloud, indices);
    if (indices && !indices->empty()) throw InvalidInputError("FastKdTree: index subsets are not supported");
    xyz_.resize(cloud->size() * 3);
    for (std::size_t i = 0; i < cloud->size(); ++i)
      for (int a = 0; a < 3; ++a) xyz_[3 * i + a] = (*cloud)[i].data[a];
    index_ = std::make_unique<Index>(flann::Matrix<float>(xyz_.data(), cloud->size(), 3),
                                     flann::KDTreeSingleIndexParams(15));
    index_->buildIndex();
  }

  int nearestKSearch(const Point& point, int k, pcl::Indices& k_indices,
                     std::vector<float>& k_sqr_distances) const override {
    k = std::min<int>(k, static_cast<int>(xyz_.size() / 3));
    k_indices.resize(k);
    k_sqr_distances.resize(k);
    if (k <= 0) return 0;
    std::vector<std::size_t> idx(k);
    flann::KNNSimpleResultSet<float> result(k);  // sorted, as pcl::search::KdTree returns them by default
    index_->findNeighbors(result, point.data, flann::SearchParams(-1, 0.0f, true));
    result.copy(idx.data(), k_sqr_distances.data(), k);
    for (int i = 0; i < k; ++i) k_indices[i] = static_cast<pcl::index_t>(idx[i]);
    return k;
  }

 private:
  using Index = flann::KDTreeSingleIndex<flann::L2_Simple<float>>;
  std::vector<float> xyz_;
  std::unique_ptr<Index> index_;
};

Cloud::Ptr voxelGrid(const Cloud::ConstPtr& in, double leaf) {
  Cloud::Ptr out(new Cloud);
  pcl::VoxelGrid<Point> grid;
  grid.setInputCloud(in);
  grid.setLeafSize(static_cast<float>(leaf), static_cast<float>(leaf), static_cast<float>(leaf));
  grid.filter(*out);
  return out;
}

/** At most \p max_points of \p in by an even stride over its order (the voxel grid's, which is spatial). */
Cloud::Ptr thin(const Cloud::Ptr& in, std::size_t max_points) {
  if (in->size() <= max_points) return in;
  Cloud::Ptr kept(new Cloud);
  kept->reserve(max_points);
  for (std::size_t i = 0; i < max_points; ++i) kept->push_back((*in)[i * in->size() / max_points]);
  return kept;
}

/** Voxel-grid centroids at \p leaf, or at the coarser leaf that keeps at most \p max_points of them (growing the
 *  leaf keeps the density even, which the coarse ICP wants), thinned by stride when a spread cloud still exceeds. */
Cloud::Ptr voxelGridCapped(const Cloud::ConstPtr& in, double leaf, std::size_t max_points) {
  Cloud::Ptr out = voxelGrid(in, leaf);
  for (int attempt = 0; attempt < 4 && out->size() > max_points; ++attempt) {
    // Surfaces dominate lidar clouds: the count falls roughly with the square of the leaf.
    leaf *= std::max(1.1, 1.05 * std::sqrt(static_cast<double>(out->size()) / static_cast<double>(max_points)));
    out = voxelGrid(in, leaf);
  }
  return thin(out, max_points);
}

FastKdTree::Ptr makeTree(const Cloud::Ptr& cloud) {
  auto tree = std::make_shared<FastKdTree>();
  tree->setInputCloud(cloud);
  return tree;
}

/** GICP's plane-to-plane covariances (Segal et al. 2009) of \p points: the principal axes of their k nearest
 *  neighbours in \p cloud with eigenvalues replaced by (eps, 1, 1), a small disc of the local surface each; and the
 *  disc normals. */
void surfaceModel(const Cloud& points, const Cloud& cloud, const FastKdTree& tree, int k, Covariances& covs,
                  std::vector<Eigen::Vector3f>& normals) {
  constexpr double kEpsilon = 1e-3;  // GICP's default disc thickness (PCL's gicp_epsilon_)
  covs.resize(points.size());
  normals.resize(points.size());
  const int kk = std::min<int>(k, static_cast<int>(cloud.size()));
#pragma omp parallel for schedule(static)
  for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(points.size()); ++i) {
    pcl::Indices nn;
    std::vector<float> d2;
    tree.nearestKSearch(points[i], kk, nn, d2);
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto j : nn) mean += cloud[j].getVector3fMap().cast<double>();
    mean /= static_cast<double>(nn.size());
    Eigen::Matrix3d c = Eigen::Matrix3d::Zero();
    for (const auto j : nn) {
      const Eigen::Vector3d d = cloud[j].getVector3fMap().cast<double>() - mean;
      c += d * d.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(c);  // ascending eigenvalues: column 0 is the normal
    const Eigen::Matrix3d& u = eig.eigenvectors();
    covs[i] = u * Eigen::Vector3d(kEpsilon, 1.0, 1.0).asDiagonal() * u.transpose();
    normals[i] = u.col(0).cast<float>();
  }
}

struct InlierStats {
  double fitness = 0.0;
  double rmse = std::numeric_limits<double>::infinity();
  double constraint = 0.0;
  Eigen::Matrix<double, 6, 6> hessian = Eigen::Matrix<double, 6, 6>::Zero();  ///< point-to-plane, see Verification
};

/** Moves \p source by \p t and counts the points with a target neighbour within \p radius. When \p normals are
 *  given, the fitness and RMSE count the points with \p structure set only (unless fewer than kMinFinePoints
 *  have it), and the constraint is the smallest eigenvalue of the inliers' mean n n^T: how well their surfaces pin
 *  the translation in its weakest direction (0: free to slide, 1/3: isotropic). */
InlierStats inlierStats(const Cloud& source, const std::vector<Eigen::Vector3f>* normals,
                        const std::vector<std::uint8_t>* structure, const Eigen::Matrix4d& t, const FastKdTree& target,
                        double radius) {
  const Eigen::Matrix3f r = t.topLeftCorner<3, 3>().cast<float>();
  const Eigen::Vector3f tr = t.topRightCorner<3, 1>().cast<float>();
  const float r2 = static_cast<float>(radius * radius);
  const bool only_structure =
      structure && std::count(structure->begin(), structure->end(), 1) >= static_cast<long>(kMinFinePoints);
  std::size_t counted = 0, inliers = 0, all_inliers = 0;
  double sum2 = 0.0;
  InlierStats s;
  Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
  pcl::Indices nn(1);
  std::vector<float> d2(1);
  for (std::size_t i = 0; i < source.size(); ++i) {
    Point q;
    q.getVector3fMap() = r * source[i].getVector3fMap() + tr;
    const bool counts = !only_structure || (*structure)[i];
    counted += counts;
    if (target.nearestKSearch(q, 1, nn, d2) != 1 || d2[0] > r2) continue;
    if (counts) {
      ++inliers;
      sum2 += d2[0];
    }
    if (normals) {
      const Eigen::Vector3d n = (r * (*normals)[i]).cast<double>();
      info += n * n.transpose();
      ++all_inliers;
      // The residual n.(T p - q) against a right perturbation T exp(d) of the pose, in the query's frame:
      // d/dt = n_q, d/dtheta = p x n_q (p, n_q: the query point and its normal before T).
      Eigen::Matrix<double, 6, 1> j;
      const Eigen::Vector3d nq = (*normals)[i].cast<double>(), pq = source[i].getVector3fMap().cast<double>();
      j << nq, pq.cross(nq);
      s.hessian.noalias() += j * j.transpose();
    }
  }
  s.fitness = counted ? static_cast<double>(inliers) / static_cast<double>(counted) : 0.0;
  if (inliers) s.rmse = std::sqrt(sum2 / static_cast<double>(inliers));
  if (all_inliers)
    s.constraint = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(info / static_cast<double>(all_inliers),
                                                                   Eigen::EigenvaluesOnly).eigenvalues()(0);
  return s;
}

/** The rotation that takes the cloud's "up" to +z: up is the mean of the normals within 45° of the current
 *  estimate (ground, floors, roofs, car tops are level whatever the sensor's tilt), refined twice from +z.
 *  Without such surfaces the sensor frame is taken as level. */
Eigen::Matrix3d levelling(const std::vector<Eigen::Vector3f>& normals) {
  constexpr double kMinAlignment = 0.7;  // cos 45°
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  for (int round = 0; round < 3; ++round) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    std::size_t count = 0;
    for (const Eigen::Vector3f& n : normals) {
      const double along = n.cast<double>().dot(up);
      if (std::abs(along) < kMinAlignment) continue;
      sum += (along < 0 ? -1.0 : 1.0) * n.cast<double>();
      ++count;
    }
    if (count < kMinFinePoints) break;
    up = sum.normalized();
  }
  return Eigen::Quaterniond::FromTwoVectors(up, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

Eigen::Matrix4d planarPose(double yaw, double x, double y) {
  Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
  t.topLeftCorner<3, 3>() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  t(0, 3) = x;
  t(1, 3) = y;
  return t;
}

}  // namespace

struct MatchVerifier::PreparedCloud::Data {
  ShapingKey key;
  Cloud::Ptr dense;                   ///< voxel_size grid: the fitness target
  Cloud::Ptr sample;                  ///< at most max_points of dense (even stride): GICP's clouds, fitness source
  Cloud::Ptr coarse;                  ///< coarse grid (capped): the hypothesis ICP
  FastKdTree::Ptr dense_tree, sample_tree, coarse_tree;
  std::shared_ptr<Covariances> covariances;  ///< of the sample's points, from their neighbours in dense
  std::vector<Eigen::Vector3f> normals;      ///< of the sample's points
  std::vector<std::uint8_t> structure;       ///< sample points off horizontal surfaces: the ones the fitness counts
  Eigen::Matrix3d level = Eigen::Matrix3d::Identity();  ///< levelled_R_sensor: BEV and coarse cloud use that frame
  int bev_size = 0;                    ///< the BEV image is bev_size x bev_size cells, row-major in (y, x)
  std::vector<float> bev_image;        ///< structure weight per cell, spread over the 3x3 neighbourhood
  std::vector<Eigen::Vector3f> bev_cells;  ///< (x, y, weight) of the cells with structure, unspread
};

std::size_t MatchVerifier::PreparedCloud::size() const { return data_->sample->size(); }

MatchVerifier::MatchVerifier() = default;

MatchVerifier::MatchVerifier(const Options& params) { setOptions(params); }

void MatchVerifier::setOptions(const Options& p) {
  const auto positive = [](double v, const char* name) {
    if (!(v > 0.0) || !std::isfinite(v))
      throw InvalidInputError(std::string("MatchVerifier: ") + name + " must be positive and finite");
  };
  positive(p.voxel_size, "voxel_size");
  positive(p.coarse_voxel_size, "coarse_voxel_size");
  positive(p.yaw_step_deg, "yaw_step_deg");
  positive(p.bev_cell, "bev_cell");
  positive(p.bev_range, "bev_range");
  positive(p.coarse_correspondence_distance, "coarse_correspondence_distance");
  positive(p.max_correspondence_distance, "max_correspondence_distance");
  positive(p.inlier_distance, "inlier_distance");
  if (!(p.max_translation >= 0.0) || !std::isfinite(p.max_translation))
    throw InvalidInputError("MatchVerifier: max_translation must be >= 0 and finite");
  if (p.yaw_step_deg > 360.0) throw InvalidInputError("MatchVerifier: yaw_step_deg must be <= 360");
  const int min_points = static_cast<int>(kMinFinePoints);
  if (p.max_points < min_points || p.max_coarse_points < min_points || p.covariance_neighbours < 3 ||
      p.num_hypotheses < 1 || p.coarse_iterations < 1 || p.gicp_iterations < 1)
    throw InvalidInputError("MatchVerifier: max_points and max_coarse_points >= 10, covariance_neighbours >= 3, "
                            "num_hypotheses, coarse_iterations and gicp_iterations >= 1 are required");
  if (!(p.min_fitness >= 0.0 && p.min_fitness <= 1.0))
    throw InvalidInputError("MatchVerifier: min_fitness must lie in [0, 1]");
  if (!(p.max_rmse > 0.0)) throw InvalidInputError("MatchVerifier: max_rmse must be positive");
  if (!(p.min_constraint >= 0.0 && p.min_constraint <= 1.0))
    throw InvalidInputError("MatchVerifier: min_constraint must lie in [0, 1]");
  params_ = p;
}

MatchVerifier::PreparedCloud::ConstPtr MatchVerifier::prepare(const PointMatrix& points) const {
  if (points.rows() == 0) throw InvalidInputError("MatchVerifier::prepare: empty cloud");
  if (!points.allFinite()) throw InvalidInputError("MatchVerifier::prepare: the cloud has a non-finite point");
  const Options& p = params_;
  Cloud::Ptr raw(new Cloud);
  raw->resize(static_cast<std::size_t>(points.rows()));
  for (Eigen::Index i = 0; i < points.rows(); ++i) (*raw)[i].getVector3fMap() = points.row(i).transpose();

  auto d = std::make_shared<PreparedCloud::Data>();
  d->key = shapingKey(p);
  d->dense = voxelGrid(raw, p.voxel_size);
  if (d->dense->size() < kMinFinePoints)
    throw InvalidInputError("MatchVerifier::prepare: fewer than 10 points remain on the " +
                            std::to_string(p.voxel_size) + " m voxel grid");
  d->sample = thin(d->dense, static_cast<std::size_t>(p.max_points));
  d->dense_tree = makeTree(d->dense);
  d->sample_tree = makeTree(d->sample);
  d->covariances = std::make_shared<Covariances>();
  surfaceModel(*d->sample, *d->dense, *d->dense_tree, p.covariance_neighbours, *d->covariances, d->normals);
  d->level = levelling(d->normals);
  for (const Eigen::Vector3f& n : d->normals)
    d->structure.push_back(std::abs((d->level * n.cast<double>()).z()) < kMaxStructureNormalZ);

  // The yaw search and the coarse ICP work in the levelled frame (z along the estimated up), so a tilted sensor
  // (hand-held, on a slope) still gives a meaningful bird's-eye view.
  Cloud::Ptr levelled(new Cloud);
  levelled->resize(raw->size());
  const Eigen::Matrix3f level = d->level.cast<float>();
  for (std::size_t i = 0; i < raw->size(); ++i)
    (*levelled)[i].getVector3fMap() = level * (*raw)[i].getVector3fMap();

  // BEV: vertical extent of the levelled points per cell, around the sensor.
  const int g = static_cast<int>(std::ceil(2.0 * p.bev_range / p.bev_cell));
  d->bev_size = g;
  const float inv_cell = static_cast<float>(1.0 / p.bev_cell), range = static_cast<float>(p.bev_range);
  const auto cellOf = [&](const Point& q) -> std::ptrdiff_t {
    const int cx = static_cast<int>(std::floor((q.x + range) * inv_cell));
    const int cy = static_cast<int>(std::floor((q.y + range) * inv_cell));
    return cx < 0 || cy < 0 || cx >= g || cy >= g ? -1 : static_cast<std::ptrdiff_t>(cy) * g + cx;
  };
  std::vector<float> lo(static_cast<std::size_t>(g) * g, std::numeric_limits<float>::infinity());
  std::vector<float> hi(lo.size(), -std::numeric_limits<float>::infinity());
  for (const Point& q : *levelled) {
    const std::ptrdiff_t c = cellOf(q);
    if (c < 0) continue;
    lo[c] = std::min(lo[c], q.z);
    hi[c] = std::max(hi[c], q.z);
  }
  d->bev_image.assign(lo.size(), 0.0f);
  for (int cy = 0; cy < g; ++cy)
    for (int cx = 0; cx < g; ++cx) {
      const std::size_t c = static_cast<std::size_t>(cy) * g + cx;
      const float extent = hi[c] - lo[c];  // -inf for empty cells
      if (!(extent >= kMinStructureExtent)) continue;
      const float w = std::min(extent, kMaxStructureExtent);
      d->bev_cells.emplace_back((cx + 0.5f) / inv_cell - range, (cy + 0.5f) / inv_cell - range, w);
      // Spread over the 3x3 neighbourhood (centre counts double) so that yaw steps and sub-cell offsets still
      // overlap: the search scores the query's cells against this smoothed image.
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          const int x = cx + dx, y = cy + dy;
          if (x < 0 || y < 0 || x >= g || y >= g) continue;
          d->bev_image[static_cast<std::size_t>(y) * g + x] += (dx == 0 && dy == 0) ? 2.0f * w : w;
        }
    }

  // Coarse cloud: the structure above the ground of each BEV cell. A planar ICP ignores z, so ground points
  // would pair with anything near them in x, y and hold every hypothesis where it started.
  Cloud::Ptr structure(new Cloud);
  for (const Point& q : *levelled) {
    const std::ptrdiff_t c = cellOf(q);
    if (c >= 0 && hi[c] - lo[c] >= kMinStructureExtent && q.z - lo[c] >= kGroundClearance) structure->push_back(q);
  }
  d->coarse = voxelGridCapped(structure->size() >= kMinFinePoints ? structure : levelled, p.coarse_voxel_size,
                              static_cast<std::size_t>(p.max_coarse_points));
  d->coarse_tree = makeTree(d->coarse);
  return PreparedCloud::ConstPtr(new PreparedCloud(std::move(d)));
}

MatchVerifier::Verification MatchVerifier::verify(const PointMatrix& query, const PointMatrix& candidate) const {
  return verify(*prepare(query), *prepare(candidate));
}

MatchVerifier::Verification MatchVerifier::verify(const PreparedCloud& query_cloud,
                                                  const PreparedCloud& candidate_cloud) const {
  const Options& p = params_;
  const PreparedCloud::Data& q = *query_cloud.data_;
  const PreparedCloud::Data& c = *candidate_cloud.data_;
  if (q.key != shapingKey(p) || c.key != shapingKey(p))
    throw InvalidInputError("MatchVerifier::verify: a cloud was prepared under other voxel/BEV parameters");

  // 1. Hypotheses (planar poses) for the unknown yaw.
  std::vector<Eigen::Matrix4d, Eigen::aligned_allocator<Eigen::Matrix4d>> hypotheses;
  const int num_yaws = std::max(1, static_cast<int>(std::lround(360.0 / p.yaw_step_deg)));
  const double yaw_step = 2.0 * kPi / num_yaws;
  if (p.initial_guess == InitialGuess::kYawSeeds) {
    for (int j = 0; j < num_yaws; ++j) hypotheses.push_back(planarPose(j * yaw_step, 0.0, 0.0));
  } else {
    // Score every (yaw, integer cell shift) by the candidate's smoothed image summed under the query's rotated
    // structure cells; keep the best shift per yaw. Cells that no shift brings onto the image are dropped and the
    // image is padded by twice the window, so the inner loop is a plain gather without bounds checks.
    const int g = c.bev_size;
    const int w = static_cast<int>(std::floor(p.max_translation / p.bev_cell));
    const int gp = g + 4 * w;
    std::vector<float> padded(static_cast<std::size_t>(gp) * gp, 0.0f);
    for (int y = 0; y < g; ++y)
      std::copy_n(c.bev_image.begin() + static_cast<std::ptrdiff_t>(y) * g, g,
                  padded.begin() + static_cast<std::ptrdiff_t>(y + 2 * w) * gp + 2 * w);
    const float inv_cell = static_cast<float>(1.0 / p.bev_cell), range = static_cast<float>(p.bev_range);
    std::vector<float> best_score(num_yaws, 0.0f);
    std::vector<int> best_dx(num_yaws, 0), best_dy(num_yaws, 0);
#pragma omp parallel for schedule(static)
    for (int j = 0; j < num_yaws; ++j) {
      const float cs = static_cast<float>(std::cos(j * yaw_step)), sn = static_cast<float>(std::sin(j * yaw_step));
      std::vector<std::ptrdiff_t> offsets;  // padded-image index of each rotated query cell at zero shift
      std::vector<float> weights;
      for (const Eigen::Vector3f& cell : q.bev_cells) {
        const int x = static_cast<int>(std::floor((cs * cell.x() - sn * cell.y() + range) * inv_cell));
        const int y = static_cast<int>(std::floor((sn * cell.x() + cs * cell.y() + range) * inv_cell));
        if (x < -w || y < -w || x >= g + w || y >= g + w) continue;  // beyond any shift's reach of the image
        offsets.push_back(static_cast<std::ptrdiff_t>(y + 2 * w) * gp + (x + 2 * w));
        weights.push_back(cell.z());
      }
      // Shifts on a 2-cell lattice first, then the 3x3 around the best of them: the 3x3-spread image is smooth
      // enough for that, and the window costs a quarter.
      const auto score = [&](int dx, int dy) {
        const std::ptrdiff_t shift = static_cast<std::ptrdiff_t>(dy) * gp + dx;
        float s = 0.0f;
        for (std::size_t i = 0; i < weights.size(); ++i) s += weights[i] * padded[offsets[i] + shift];
        return s;
      };
      float best = 0.0f;
      int bx = 0, by = 0;
      for (int dy = -w + (w % 2); dy <= w; dy += 2)
        for (int dx = -w + (w % 2); dx <= w; dx += 2) {
          const float s = score(dx, dy);
          if (s > best) best = s, bx = dx, by = dy;
        }
      const int cx = bx, cy = by;
      for (int dy = std::max(-w, cy - 1); dy <= std::min(w, cy + 1); ++dy)
        for (int dx = std::max(-w, cx - 1); dx <= std::min(w, cx + 1); ++dx) {
          const float s = score(dx, dy);
          if (s > best) best = s, bx = dx, by = dy;
        }
      best_score[j] = best;
      best_dx[j] = bx;
      best_dy[j] = by;
    }
    // The num_hypotheses best local maxima over the (circular) yaw axis, ties to the smaller yaw.
    std::vector<int> peaks;
    for (int j = 0; j < num_yaws; ++j) {
      const float left = best_score[(j + num_yaws - 1) % num_yaws], right = best_score[(j + 1) % num_yaws];
      if (num_yaws < 3 || (best_score[j] >= left && best_score[j] > right)) peaks.push_back(j);
    }
    if (peaks.empty()) peaks.push_back(0);  // a flat score (no structure at all): one zero-yaw hypothesis
    std::stable_sort(peaks.begin(), peaks.end(), [&](int a, int b) { return best_score[a] > best_score[b]; });
    peaks.resize(std::min<std::size_t>(peaks.size(), static_cast<std::size_t>(p.num_hypotheses)));
    for (const int j : peaks)
      hypotheses.push_back(planarPose(j * yaw_step, best_dx[j] * p.bev_cell, best_dy[j] * p.bev_cell));
  }

  // 2. Planar ICP of each hypothesis on the coarse grids; the best coarse inlier fraction wins.
  const int n = static_cast<int>(hypotheses.size());
  std::vector<double> coarse_fitness(n, -1.0);
  std::vector<Eigen::Matrix4d, Eigen::aligned_allocator<Eigen::Matrix4d>> refined(n);
#pragma omp parallel for schedule(dynamic)
  for (int h = 0; h < n; ++h) {
    pcl::IterativeClosestPoint<Point, Point> icp;
    icp.setTransformationEstimation(
        pcl::make_shared<pcl::registration::TransformationEstimation2D<Point, Point>>());
    icp.setInputSource(q.coarse);
    icp.setInputTarget(c.coarse);
    icp.setSearchMethodSource(q.coarse_tree, true);
    icp.setSearchMethodTarget(c.coarse_tree, true);
    icp.setMaxCorrespondenceDistance(p.coarse_correspondence_distance);
    icp.setMaximumIterations(p.coarse_iterations);
    icp.setTransformationEpsilon(1e-6);
    Cloud aligned;
    icp.align(aligned, hypotheses[h].cast<float>());
    refined[h] = icp.getFinalTransformation().cast<double>();
    coarse_fitness[h] =
        inlierStats(*q.coarse, nullptr, nullptr, refined[h], *c.coarse_tree, 0.5 * p.coarse_voxel_size).fitness;
  }
  const int best = static_cast<int>(std::max_element(coarse_fitness.begin(), coarse_fitness.end()) -
                                    coarse_fitness.begin());

  // 3. GICP (6-DoF) in the sensor frames from the best hypothesis, with the prepared trees and covariances.
  Eigen::Matrix4d q_level = Eigen::Matrix4d::Identity(), c_unlevel = Eigen::Matrix4d::Identity();
  q_level.topLeftCorner<3, 3>() = q.level;
  c_unlevel.topLeftCorner<3, 3>() = c.level.transpose();
  const Eigen::Matrix4d guess = c_unlevel * refined[best] * q_level;
  Gicp gicp;
  gicp.setInputSource(q.sample);
  gicp.setSourceCovariances(q.covariances);
  gicp.setInputTarget(c.sample);
  gicp.setTargetCovariances(c.covariances);
  gicp.setSearchMethodSource(q.sample_tree, true);
  gicp.setSearchMethodTarget(c.sample_tree, true);
  gicp.setMaxCorrespondenceDistance(p.max_correspondence_distance);
  gicp.setMaximumIterations(p.gicp_iterations);
  Cloud aligned;
  gicp.align(aligned, guess.cast<float>());

  Verification v;
  // PCL's GICP also reports convergence when it stops at the iteration cap: only a stop before it counts here.
  // Its pose is kept either way unless the optimisation failed (too few correspondences).
  v.converged = gicp.hasConverged() && gicp.iters() < p.gicp_iterations;
  v.candidate_T_query = gicp.hasConverged() ? gicp.getFinalTransformation().cast<double>() : guess;
  const InlierStats stats =
      inlierStats(*q.sample, &q.normals, &q.structure, v.candidate_T_query, *c.dense_tree, p.inlier_distance);
  v.fitness = stats.fitness;
  v.rmse = stats.rmse;
  v.constraint = stats.constraint;
  // Residuals of about the inlier RMSE, never below 5 cm (a surface's noise): a tight fit is not trusted beyond it.
  const double sigma = std::max(std::isfinite(stats.rmse) ? stats.rmse : p.inlier_distance, 0.05);
  v.information = stats.hessian / (sigma * sigma);
  v.verified = v.converged && v.fitness >= p.min_fitness && v.rmse <= p.max_rmse && v.constraint >= p.min_constraint;
  return v;
}

std::vector<MatchVerifier::VerifiedMatch> MatchVerifier::rerank(const PointMatrix& query,
                                                                const std::vector<Candidate>& candidates) const {
  return rerank(*prepare(query), candidates);
}

std::vector<MatchVerifier::VerifiedMatch> MatchVerifier::rerank(const PreparedCloud& query,
                                                                const std::vector<Candidate>& candidates) const {
  for (const Candidate& c : candidates)
    if (!c.cloud) throw InvalidInputError("MatchVerifier::rerank: candidate " + std::to_string(c.id) + " has no cloud");
  std::vector<VerifiedMatch> out(candidates.size());
  std::vector<std::string> errors(candidates.size());
#pragma omp parallel for schedule(dynamic)
  for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(candidates.size()); ++i) {
    out[i].id = candidates[i].id;
    out[i].distance = candidates[i].distance;
    out[i].rank_before = static_cast<std::size_t>(i);
    try {  // exceptions must not leave an OpenMP region
      out[i].verification = verify(query, *candidates[i].cloud);
    } catch (const std::exception& e) {
      errors[i] = e.what();
    }
  }
  for (const std::string& e : errors)
    if (!e.empty()) throw InvalidInputError(e);
  std::stable_sort(out.begin(), out.end(), [](const VerifiedMatch& a, const VerifiedMatch& b) {
    if (a.verification.verified != b.verification.verified) return a.verification.verified;
    if (a.verification.fitness != b.verification.fitness) return a.verification.fitness > b.verification.fitness;
    return a.distance < b.distance;
  });
  return out;
}

}  // namespace pcl_hfl
