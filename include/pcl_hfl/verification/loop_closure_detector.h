// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file loop_closure_detector.h Loop closures of one recording: keyframes arrive in order with their descriptors;
 *  each is compared with the keyframes far enough back along the trajectory (never the last metres or seconds,
 *  which look alike because they are the same place a moment ago), the nearest by descriptor are verified by
 *  registration, and the best verified one is a closure with its relative 6-DoF pose and information matrix.
 *
 *  \code
 *  pcl_hfl::LoopClosureDetector detector(descriptor_size);
 *  for (each keyframe k) {
 *    if (auto c = detector.add(describe(k.points), k.points, {k.pose, k.time})) back_end.addEdge(*c);
 *  }
 *  \endcode
 *  Figures and method: docs/loop_closure.md. */
#include <cstddef>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include <pcl_hfl/point_matrix.h>
#include <pcl_hfl/verification/match_verifier.h>

namespace pcl_hfl {

/** Keyframe `query` is the place of the earlier keyframe `match`. */
struct LoopClosure {
  std::size_t query = 0, match = 0;
  float distance = 0.0f;                      ///< descriptor (L2) distance
  MatchVerifier::Verification verification;   ///< candidate_T_query is match_T_query; information, fitness
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW
};

class LoopClosureDetector {
 public:
  struct Options {
    /** With poses: a keyframe may close only with keyframes at least this far back along the trajectory (m). */
    double min_travel = 30.0;
    /** ... and at least this long ago (s); without poses this alone decides. */
    double min_time_gap = 0.0;
    /** Nearest eligible keyframes by descriptor that are verified (the registration is the costly part). */
    int candidates = 2;
    /** With poses: a closure's registered relative position may differ from the poses' by at most this fraction of
     *  the travel between its keyframes plus drift_floor metres (odometry drifts by a few percent of the distance;
     *  a straight road that registers metres off is not a loop). Infinity: no check. */
    double max_drift = 0.1;
    double drift_floor = 3.0;
    /** Candidates farther than this in descriptor space are not verified. */
    float max_distance = std::numeric_limits<float>::infinity();
    MatchVerifier::Options verification;
  };

  /** Where and when a keyframe was taken; either may be unknown. */
  struct Keyframe {
    std::optional<Eigen::Isometry3d> pose;  ///< map_T_sensor (odometry or SLAM)
    double time = std::numeric_limits<double>::quiet_NaN();  ///< seconds
  };

  /** \throws InvalidInputError for a descriptor size < 1, candidates < 1, negative gaps, bad verification params. */
  LoopClosureDetector(int descriptor_size, const Options& options);
  explicit LoopClosureDetector(int descriptor_size);

  const Options& getOptions() const { return options_; }
  std::size_t size() const { return keyframes_.size(); }

  /** Adds the next keyframe (number size()) and returns its closure with an earlier keyframe, if one is verified.
   *  Poses must be given for every keyframe or for none; without them, time decides (min_time_gap > 0 needed).
   *  \throws InvalidInputError for a descriptor of the wrong size or not finite, a cloud the verifier cannot use,
   *  a keyframe with a pose after ones without (or the reverse), a time before the previous one, or no pose and
   *  no time when the gap needs it. */
  std::optional<LoopClosure> add(const std::vector<float>& descriptor, const PointMatrix& points,
                                 const Keyframe& keyframe);

  /** Every closure found so far, in keyframe order. */
  const std::vector<LoopClosure>& getClosures() const { return closures_; }
  /** Path length from the first keyframe to keyframe \p i (0 without poses). */
  double getTravel(std::size_t i) const { return travel_.at(i); }
  /** Whether keyframe \p query may close with the earlier keyframe \p match under the options. */
  bool isEligible(std::size_t query, std::size_t match) const;

 private:
  struct Stored {
    Keyframe keyframe;
    MatchVerifier::PreparedCloud::ConstPtr cloud;
  };
  Options options_;
  int descriptor_size_;
  MatchVerifier verifier_;
  std::vector<float> descriptors_;
  std::vector<Stored> keyframes_;
  std::vector<double> travel_;
  std::vector<LoopClosure> closures_;
};

/** Closures scored against a trajectory taken as the truth (e.g. the sequence's SLAM poses). */
struct LoopClosureScore {
  std::size_t closures = 0;
  std::size_t correct = 0;    ///< relative pose within the tolerances of the truth's
  std::size_t revisits = 0;   ///< keyframes with an eligible earlier keyframe within revisit_radius
  std::size_t recalled = 0;   ///< revisits with a correct closure
  std::vector<bool> correct_closures;  ///< per closure of getClosures()
  double precision() const { return closures ? double(correct) / double(closures) : 1.0; }
  double recall() const { return revisits ? double(recalled) / double(revisits) : 1.0; }
};

struct LoopClosureScoreOptions {
  double max_translation_error = 2.0;  ///< m
  double max_rotation_error_deg = 5.0;
  double revisit_radius = 5.0;         ///< m between the positions of a revisit and its earlier keyframe
};

/** Scores \p detector's closures against \p truth (map_T_sensor per keyframe, as many as keyframes): a closure is
 *  correct when match_T_query is within the tolerances of truth[match]^-1 truth[query]. \throws InvalidInputError
 *  for a truth of the wrong length. */
LoopClosureScore scoreLoopClosures(const LoopClosureDetector& detector, const std::vector<Eigen::Isometry3d>& truth,
                                   const LoopClosureScoreOptions& options = LoopClosureScoreOptions());

/** Translation (m) and rotation (deg) of a^-1 b. */
std::pair<double, double> poseError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b);

}  // namespace pcl_hfl
