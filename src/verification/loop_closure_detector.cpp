// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/verification/loop_closure_detector.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {

LoopClosureDetector::LoopClosureDetector(int descriptor_size, const Options& options)
    : options_(options), descriptor_size_(descriptor_size), verifier_(options.verification) {
  if (descriptor_size < 1) throw InvalidInputError("LoopClosureDetector: the descriptor size must be >= 1");
  if (options.candidates < 1) throw InvalidInputError("LoopClosureDetector: candidates must be >= 1");
  if (!(options.min_travel >= 0.0) || !(options.min_time_gap >= 0.0))
    throw InvalidInputError("LoopClosureDetector: the minimum travel and time gap must be >= 0");
  if (!(options.max_drift >= 0.0) || !(options.drift_floor >= 0.0))
    throw InvalidInputError("LoopClosureDetector: the drift allowance must be >= 0");
  if (!(options.max_distance > 0.0f)) throw InvalidInputError("LoopClosureDetector: max_distance must be > 0");
}

LoopClosureDetector::LoopClosureDetector(int descriptor_size) : LoopClosureDetector(descriptor_size, Options()) {}

bool LoopClosureDetector::isEligible(std::size_t query, std::size_t match) const {
  if (match >= query) return false;
  const Keyframe& q = keyframes_[query].keyframe;
  const Keyframe& m = keyframes_[match].keyframe;
  if (q.pose && travel_[query] - travel_[match] < options_.min_travel) return false;
  if (options_.min_time_gap > 0.0 && !(q.time - m.time >= options_.min_time_gap)) return false;
  return true;
}

std::optional<LoopClosure> LoopClosureDetector::add(const std::vector<float>& descriptor, const PointMatrix& points,
                                                    const Keyframe& keyframe) {
  const std::size_t i = keyframes_.size();
  const std::string which = "keyframe " + std::to_string(i);
  if (descriptor.size() != static_cast<std::size_t>(descriptor_size_))
    throw InvalidInputError(which + ": a descriptor of " + std::to_string(descriptor.size()) + " values, expected " +
                            std::to_string(descriptor_size_));
  for (float v : descriptor)
    if (!std::isfinite(v)) throw InvalidInputError(which + ": the descriptor is not finite");
  if (i > 0 && keyframe.pose.has_value() != keyframes_.back().keyframe.pose.has_value())
    throw InvalidInputError(which + ": poses must be given for every keyframe or for none");
  if (!keyframe.pose && options_.min_time_gap <= 0.0)
    throw InvalidInputError(which + ": without poses a minimum time gap (> 0 s) decides which keyframes may close");
  if (options_.min_time_gap > 0.0 && !std::isfinite(keyframe.time))
    throw InvalidInputError(which + ": no time, and the minimum time gap needs one");
  if (i > 0 && std::isfinite(keyframe.time) && keyframe.time < keyframes_.back().keyframe.time)
    throw InvalidInputError(which + ": its time lies before the previous keyframe's");
  if (keyframe.pose && !keyframe.pose->matrix().allFinite())
    throw InvalidInputError(which + ": the pose is not finite");

  double travel = 0.0;
  if (i > 0 && keyframe.pose)
    travel = travel_.back() + (keyframe.pose->translation() - keyframes_.back().keyframe.pose->translation()).norm();
  MatchVerifier::PreparedCloud::ConstPtr cloud;
  try {
    cloud = verifier_.prepare(points);
  } catch (const InvalidInputError& e) {
    throw InvalidInputError(which + ": " + e.what());
  }
  descriptors_.insert(descriptors_.end(), descriptor.begin(), descriptor.end());
  keyframes_.push_back({keyframe, cloud});
  travel_.push_back(travel);

  // The nearest eligible keyframes by descriptor (exact: a recording's keyframes are few thousand at most).
  std::vector<std::pair<float, std::size_t>> nearest;
  const float* q = descriptors_.data() + i * static_cast<std::size_t>(descriptor_size_);
  for (std::size_t j = 0; j < i; ++j) {
    if (!isEligible(i, j)) continue;
    const float* d = descriptors_.data() + j * static_cast<std::size_t>(descriptor_size_);
    float sum = 0.0f;
    for (int k = 0; k < descriptor_size_; ++k) sum += (q[k] - d[k]) * (q[k] - d[k]);
    const float distance = std::sqrt(sum);
    if (distance <= options_.max_distance) nearest.emplace_back(distance, j);
  }
  if (nearest.empty()) return std::nullopt;
  const std::size_t keep = std::min<std::size_t>(nearest.size(), static_cast<std::size_t>(options_.candidates));
  std::partial_sort(nearest.begin(), nearest.begin() + static_cast<std::ptrdiff_t>(keep), nearest.end());
  std::vector<MatchVerifier::Candidate> candidates;
  for (std::size_t c = 0; c < keep; ++c)
    candidates.push_back({nearest[c].second, nearest[c].first, keyframes_[nearest[c].second].cloud});
  for (const MatchVerifier::VerifiedMatch& m : verifier_.rerank(*cloud, candidates)) {
    if (!m.verification.verified) break;  // verified ones come first
    if (keyframe.pose) {
      const Eigen::Vector3d by_poses = (keyframes_[m.id].keyframe.pose->inverse() * *keyframe.pose).translation();
      const double drift = (m.verification.candidate_T_query.topRightCorner<3, 1>() - by_poses).norm();
      if (drift > options_.max_drift * (travel_[i] - travel_[m.id]) + options_.drift_floor) continue;
    }
    LoopClosure closure;
    closure.query = i;
    closure.match = m.id;
    closure.distance = m.distance;
    closure.verification = m.verification;
    closures_.push_back(closure);
    return closure;
  }
  return std::nullopt;
}

std::pair<double, double> poseError(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  const Eigen::Isometry3d d = a.inverse() * b;
  const double cos_angle = std::clamp((d.linear().trace() - 1.0) / 2.0, -1.0, 1.0);
  return {d.translation().norm(), std::acos(cos_angle) * 180.0 / M_PI};
}

LoopClosureScore scoreLoopClosures(const LoopClosureDetector& detector, const std::vector<Eigen::Isometry3d>& truth,
                                   const LoopClosureScoreOptions& options) {
  if (truth.size() != detector.size())
    throw InvalidInputError("scoring loop closures: " + std::to_string(truth.size()) + " true poses for " +
                            std::to_string(detector.size()) + " keyframes");
  LoopClosureScore score;
  std::vector<bool> recalled(truth.size(), false);
  for (const LoopClosure& c : detector.getClosures()) {
    ++score.closures;
    const Eigen::Isometry3d expected = truth[c.match].inverse() * truth[c.query];
    const auto [dt, dr] = poseError(expected, Eigen::Isometry3d(c.verification.candidate_T_query));
    const bool correct = dt <= options.max_translation_error && dr <= options.max_rotation_error_deg;
    score.correct_closures.push_back(correct);
    if (correct) {
      ++score.correct;
      recalled[c.query] = true;
    }
  }
  for (std::size_t i = 0; i < truth.size(); ++i) {
    bool revisit = false;
    for (std::size_t j = 0; j < i && !revisit; ++j)
      revisit = detector.isEligible(i, j) &&
                (truth[i].translation() - truth[j].translation()).norm() <= options.revisit_radius;
    if (!revisit) continue;
    ++score.revisits;
    score.recalled += recalled[i];
  }
  return score;
}

}  // namespace pcl_hfl
