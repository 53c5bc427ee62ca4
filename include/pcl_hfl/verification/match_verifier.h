// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file match_verifier.h Geometric verification of retrieval candidates: the descriptors say "this place looks
 *  alike", registration says "and the clouds fit at this relative pose". It re-ranks the top-k and gives each
 *  candidate a relative 6-DoF pose, a fitness and a verified flag. Method and figures: docs/verification.md.
 *
 *  \code
 *  pcl_hfl::MatchVerifier verifier;                                    // defaults suit 360° and forward lidars
 *  auto db = verifier.prepare(candidate_points);                       // once per database submap, then reuse
 *  pcl_hfl::MatchVerifier::Verification v = verifier.verify(*verifier.prepare(query_points), *db);
 *  if (v.verified) use(v.candidate_T_query);                           // maps query points into the candidate
 *  \endcode
 *  Thread-safe for concurrent const calls; prepared clouds are immutable and may be shared between threads. */
#include <cstddef>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {

class MatchVerifier {
 public:
  using Ptr = std::shared_ptr<MatchVerifier>;
  using ConstPtr = std::shared_ptr<const MatchVerifier>;

  /** How the relative yaw (unknown: the descriptors are yaw-invariant) and a first translation are found before
   *  the fine registration. Both give hypotheses that a coarse planar ICP refines; the best goes to GICP. */
  enum class InitialGuess {
    kBevCorrelation,  ///< correlate bird's-eye "vertical extent" images over a yaw x translation grid (default)
    kYawSeeds,        ///< start the coarse ICP from every yaw_step_deg with zero translation
  };

  /** Everything that decides the result. Distances in metres, angles in degrees. */
  struct Options {
    InitialGuess initial_guess = InitialGuess::kBevCorrelation;
    double voxel_size = 0.5;         ///< fine voxel grid (dense cloud): the fitness target, GICP's neighbourhoods
    double coarse_voxel_size = 2.0;  ///< coarse grid of the hypothesis ICP
    int max_points = 1500;           ///< GICP's points per cloud, an even stride of the fine grid; bounds cost
    int max_coarse_points = 400;     ///< the same cap for the coarse grid
    int covariance_neighbours = 15;  ///< k of the GICP point covariances
    double yaw_step_deg = 10.0;      ///< yaw grid of the BEV search, or the spacing of the yaw seeds
    double bev_cell = 2.0;           ///< BEV image cell
    double bev_range = 50.0;         ///< BEV images cover |x|, |y| <= bev_range around each sensor
    double max_translation = 24.0;   ///< BEV search window for the relative x, y
    int num_hypotheses = 3;          ///< BEV: best distinct yaw peaks passed to the coarse ICP
    int coarse_iterations = 15;      ///< planar (x, y, yaw) ICP iterations per hypothesis
    double coarse_correspondence_distance = 4.0;  ///< of the coarse ICP
    int gicp_iterations = 20;        ///< outer GICP iterations
    double max_correspondence_distance = 2.0;     ///< of GICP
    double inlier_distance = 0.5;    ///< a query point is an inlier when a candidate point is this close
    double min_fitness = 0.5;        ///< verified needs fitness (inlier fraction) >= this ...
    double max_rmse = std::numeric_limits<double>::infinity();  ///< ... inlier RMSE <= this ...
    double min_constraint = 0.04;    ///< ... constraint >= this (0 disables), and convergence
  };

  /** A cloud ready for registration: voxel grids, search trees, GICP covariances and BEV image. Made by prepare()
   *  under the parameters that shape it (voxel sizes, max_points, covariance_neighbours, BEV cell and range); using
   *  it under other values throws. Immutable, so one database submap is prepared once and shared across queries. */
  class PreparedCloud {
   public:
    using Ptr = std::shared_ptr<PreparedCloud>;
    using ConstPtr = std::shared_ptr<const PreparedCloud>;
    /** GICP points kept (at most max_points). */
    std::size_t size() const;

   private:
    friend class MatchVerifier;
    struct Data;  // defined in the source: PCL's registration types stay out of this header
    explicit PreparedCloud(std::shared_ptr<const Data> data) : data_(std::move(data)) {}
    std::shared_ptr<const Data> data_;
  };

  /** The outcome for one query/candidate pair. */
  struct Verification {
    Eigen::Matrix4d candidate_T_query = Eigen::Matrix4d::Identity();  ///< maps query points into the candidate
    double fitness = 0.0;   ///< fraction of the query's structure points (surfaces not horizontal: ground fits
                            ///< anywhere) with a candidate point within inlier_distance
    double rmse = std::numeric_limits<double>::infinity();  ///< RMS distance of those inliers
    double constraint = 0.0;  ///< smallest eigenvalue of the inliers' mean normal outer product: how firmly the
                              ///< fit pins the translation in its weakest direction (0: slides, e.g. a straight
                              ///< tunnel-like road; 1/3: isotropic)
    bool verified = false;  ///< converged, fitness >= min_fitness, rmse <= max_rmse, constraint >= min_constraint
    bool converged = false; ///< GICP stopped by its own criterion before gicp_iterations
    /** How firmly the fit pins each direction of the pose: the point-to-plane Gauss-Newton information of the
     *  inliers (J^T J / sigma^2, sigma = max(rmse, 5 cm)) for a right perturbation candidate_T_query * exp(d),
     *  d = (x, y, z, rotation vector) in the query's frame: what a pose-graph back end weighs the edge with. */
    Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Zero();
    EIGEN_MAKE_ALIGNED_OPERATOR_NEW
  };

  /** A retrieval candidate to re-rank: its id (yours, e.g. the index row), descriptor distance and cloud. */
  struct Candidate {
    std::size_t id = 0;
    float distance = 0.0f;
    PreparedCloud::ConstPtr cloud;
  };

  /** A re-ranked candidate. */
  struct VerifiedMatch {
    std::size_t id = 0;
    float distance = 0.0f;
    std::size_t rank_before = 0;  ///< 0-based position in the list given to rerank()
    Verification verification;
    EIGEN_MAKE_ALIGNED_OPERATOR_NEW
  };

  MatchVerifier();
  explicit MatchVerifier(const Options& params);

  /** \throws InvalidInputError on non-positive sizes, counts or steps, or thresholds out of range. */
  void setOptions(const Options& params);
  const Options& getOptions() const { return params_; }

  /** Voxel grids, trees, covariances, BEV image of \p points (sensor frame, z up).
   *  \throws InvalidInputError on an empty cloud, a non-finite point, or fewer than 10 fine points. */
  PreparedCloud::ConstPtr prepare(const PointMatrix& points) const;

  /** Registers \p query to \p candidate. Deterministic (the same result for any thread count).
   *  \throws InvalidInputError for a cloud prepared under other parameters. */
  Verification verify(const PreparedCloud& query, const PreparedCloud& candidate) const;
  /** Prepares both, then verify(). \throws InvalidInputError as prepare(). */
  Verification verify(const PointMatrix& query, const PointMatrix& candidate) const;

  /** Verifies every candidate (in parallel over candidates with OpenMP) and sorts them: verified first, then by
   *  fitness (descending), then by descriptor distance, then by the given order.
   *  \throws InvalidInputError for a candidate without a cloud or one prepared under other parameters. */
  std::vector<VerifiedMatch> rerank(const PreparedCloud& query, const std::vector<Candidate>& candidates) const;
  std::vector<VerifiedMatch> rerank(const PointMatrix& query, const std::vector<Candidate>& candidates) const;

 private:
  Options params_;
};

}  // namespace pcl_hfl
