// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file transform_buffer.h Poses over time, looked up at a cloud's stamp: one frame's track (odometry) and the tree
 *  of frames that /tf and /tf_static describe, chained from one frame to another. */
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include <pcl_hfl/bags/ros_messages.h>

namespace pcl_hfl {
namespace bags {

/** How far a lookup reaches from the recorded poses. */
struct PoseLookupOptions {
  /** Between two recorded poses at most this far apart (s), the pose is interpolated (translation linearly, rotation
   *  by slerp). */
  double max_gap = 1.0;
  /** Otherwise (outside the track, or across a longer gap) the nearest recorded pose is taken when it is at most this
   *  far away (s); beyond it there is no pose. */
  double tolerance = 0.05;
};

/** The poses of one frame, by time. */
class PoseTrack {
 public:
  void add(std::int64_t stamp_ns, const Eigen::Isometry3d& pose);
  /** \return false when \p stamp_ns is out of reach (PoseLookupOptions). */
  bool lookup(std::int64_t stamp_ns, const PoseLookupOptions& params, Eigen::Isometry3d* pose) const;
  std::size_t size() const { return times_.size(); }
  bool empty() const { return times_.empty(); }
  std::int64_t front() const;  ///< the first stamp (after sorting)
  std::int64_t back() const;   ///< the last stamp

 private:
  void sort() const;
  mutable std::vector<std::int64_t> times_;
  mutable std::vector<Eigen::Isometry3d, Eigen::aligned_allocator<Eigen::Isometry3d>> poses_;
  mutable bool sorted_ = true;
};

/** The frames of /tf (dynamic: each edge a PoseTrack) and /tf_static (fixed). A frame has one parent: the first
 *  one a transform names (later transforms of that child from another parent are ignored, as tf2 warns). */
class TransformBuffer {
 public:
  void add(const TransformStamped& transform, bool is_static);
  /** target_T_source at \p stamp_ns through the tree (up from both frames to their nearest common ancestor).
   *  \return false when a dynamic edge of the chain has no pose within reach. */
  bool lookup(const std::string& target, const std::string& source, std::int64_t stamp_ns,
              const PoseLookupOptions& params, Eigen::Isometry3d* target_T_source) const;
  /** Whether the two frames are in one tree. */
  bool connected(const std::string& target, const std::string& source) const;
  /** The frames it knows, space-separated (for messages). */
  std::string describeFrames() const;

 private:
  struct Edge {
    std::string parent;
    bool is_static = false;
    Eigen::Isometry3d fixed = Eigen::Isometry3d::Identity();
    PoseTrack track;
  };
  std::vector<std::string> chain(const std::string& frame) const;
  bool upTo(const std::vector<std::string>& chain, const std::string& ancestor, std::int64_t stamp_ns,
            const PoseLookupOptions& params, Eigen::Isometry3d* ancestor_T_frame) const;
  std::map<std::string, Edge> edges_;  ///< by child frame
};

}  // namespace bags
}  // namespace pcl_hfl
