// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/bags/transform_buffer.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <set>

namespace pcl_hfl {
namespace bags {

void PoseTrack::add(std::int64_t stamp_ns, const Eigen::Isometry3d& pose) {
  if (!times_.empty() && stamp_ns < times_.back()) sorted_ = false;
  times_.push_back(stamp_ns);
  poses_.push_back(pose);
}

void PoseTrack::sort() const {
  if (sorted_) return;
  std::vector<std::size_t> order(times_.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return times_[a] < times_[b]; });
  std::vector<std::int64_t> t;
  std::vector<Eigen::Isometry3d, Eigen::aligned_allocator<Eigen::Isometry3d>> p;
  for (std::size_t i : order) {
    t.push_back(times_[i]);
    p.push_back(poses_[i]);
  }
  times_.swap(t);
  poses_.swap(p);
  sorted_ = true;
}

std::int64_t PoseTrack::front() const {
  sort();
  return times_.front();
}

std::int64_t PoseTrack::back() const {
  sort();
  return times_.back();
}

bool PoseTrack::lookup(std::int64_t stamp, const PoseLookupOptions& params, Eigen::Isometry3d* pose) const {
  if (times_.empty()) return false;
  sort();
  const auto it = std::lower_bound(times_.begin(), times_.end(), stamp);
  const std::size_t i = static_cast<std::size_t>(it - times_.begin());
  if (i < times_.size() && times_[i] == stamp) {
    *pose = poses_[i];
    return true;
  }
  const double gap_limit = params.max_gap * 1e9, tolerance = params.tolerance * 1e9;
  if (i > 0 && i < times_.size() && static_cast<double>(times_[i] - times_[i - 1]) <= gap_limit) {
    const double s = static_cast<double>(stamp - times_[i - 1]) / static_cast<double>(times_[i] - times_[i - 1]);
    const Eigen::Quaterniond a(poses_[i - 1].linear()), b(poses_[i].linear());
    *pose = Eigen::Isometry3d::Identity();
    pose->linear() = a.slerp(s, b).toRotationMatrix();
    pose->translation() = (1.0 - s) * poses_[i - 1].translation() + s * poses_[i].translation();
    return true;
  }
  // The nearest recorded pose, when near enough.
  std::size_t best = times_.size();
  double best_gap = tolerance;
  for (std::size_t j : {i - 1, i})
    if (j < times_.size() && std::abs(static_cast<double>(times_[j] - stamp)) <= best_gap) {
      best = j;
      best_gap = std::abs(static_cast<double>(times_[j] - stamp));
    }
  if (best == times_.size()) return false;
  *pose = poses_[best];
  return true;
}

void TransformBuffer::add(const TransformStamped& t, bool is_static) {
  if (t.child_frame_id.empty() || t.frame_id == t.child_frame_id) return;
  auto found = edges_.find(t.child_frame_id);
  if (found == edges_.end()) {
    found = edges_.emplace(t.child_frame_id, Edge()).first;
    found->second.parent = t.frame_id;
  } else if (found->second.parent != t.frame_id) {
    return;
  }
  Edge& e = found->second;
  if (is_static) {
    e.is_static = true;
    e.fixed = t.transform;
  } else {
    e.track.add(t.stamp_ns, t.transform);
  }
}

std::vector<std::string> TransformBuffer::chain(const std::string& frame) const {
  std::vector<std::string> out{frame};
  std::set<std::string> seen{frame};
  for (auto e = edges_.find(frame); e != edges_.end(); e = edges_.find(out.back())) {
    if (!seen.insert(e->second.parent).second) break;  // a cycle: stop at its first repeat
    out.push_back(e->second.parent);
  }
  return out;
}

bool TransformBuffer::connected(const std::string& target, const std::string& source) const {
  const auto a = chain(target), b = chain(source);
  return std::find(a.begin(), a.end(), b.back()) != a.end() || std::find(b.begin(), b.end(), a.back()) != b.end();
}

bool TransformBuffer::upTo(const std::vector<std::string>& frames, const std::string& ancestor, std::int64_t stamp,
                           const PoseLookupOptions& params, Eigen::Isometry3d* ancestor_T_frame) const {
  *ancestor_T_frame = Eigen::Isometry3d::Identity();
  for (const auto& f : frames) {
    if (f == ancestor) return true;
    const Edge& e = edges_.at(f);
    Eigen::Isometry3d parent_T_f;
    if (e.is_static)
      parent_T_f = e.fixed;
    else if (!e.track.lookup(stamp, params, &parent_T_f))
      return false;
    *ancestor_T_frame = parent_T_f * *ancestor_T_frame;
  }
  return true;
}

bool TransformBuffer::lookup(const std::string& target, const std::string& source, std::int64_t stamp,
                             const PoseLookupOptions& params, Eigen::Isometry3d* target_T_source) const {
  const auto up_target = chain(target), up_source = chain(source);
  std::string ancestor;
  for (const auto& f : up_source)
    if (std::find(up_target.begin(), up_target.end(), f) != up_target.end()) {
      ancestor = f;
      break;
    }
  if (ancestor.empty()) return false;
  Eigen::Isometry3d a_T_target, a_T_source;
  if (!upTo(up_target, ancestor, stamp, params, &a_T_target) || !upTo(up_source, ancestor, stamp, params, &a_T_source))
    return false;
  *target_T_source = a_T_target.inverse() * a_T_source;
  return true;
}

std::string TransformBuffer::describeFrames() const {
  std::set<std::string> frames;
  for (const auto& [child, e] : edges_) {
    frames.insert(child);
    frames.insert(e.parent);
  }
  std::string s;
  for (const auto& f : frames) {
    if (s.size() > 200) return s + " ...";
    s += (s.empty() ? "" : " ") + f.substr(0, 40);
  }
  return s.empty() ? "none" : s;
}

}  // namespace bags
}  // namespace pcl_hfl
