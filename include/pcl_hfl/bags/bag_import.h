// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file bag_import.h From a robot's recording to the sequence layout the other tools read: the clouds of one
 *  PointCloud2 topic, each with a map-frame pose (from odometry or the /tf tree, at the cloud's header stamp) and its
 *  time, written through datasets::SequenceWriter (scans/NNNNNN.pcd, poses.txt, times.txt). docs/rosbags.md. */
#include <cstddef>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <pcl_hfl/bags/transform_buffer.h>

namespace pcl_hfl {
namespace bags {

/** Where the clouds' poses come from. */
enum class PoseSource {
  kOdometry,    ///< nav_msgs/Odometry on odometry_topic (then /tf_static from its child frame to the cloud frame)
  kTransforms,  ///< the /tf (+ /tf_static) chain world_frame -> sensor_frame
  kIdentity,    ///< every cloud at the origin (only when asked for)
};

struct BagImportOptions {
  std::string cloud_topic;
  PoseSource pose_source = PoseSource::kOdometry;
  std::string odometry_topic;
  std::string world_frame;
  std::string sensor_frame;  ///< empty: each cloud's header.frame_id
  std::string tf_topic = "/tf", tf_static_topic = "/tf_static";
  /** Clouds whose header stamp lies in [start, end] seconds after the bag's first message. */
  double start = 0.0, end = std::numeric_limits<double>::infinity();
  std::size_t every = 1;    ///< keep every K-th cloud of the range (1: all)
  double min_motion = 0.0;  ///< keep a cloud only this far (m) from the last kept one (0: all)
  PoseLookupOptions lookup;

  /** \throws InvalidInputError for a missing topic or frame, a zero every, negative distances or times. */
  void validate() const;
};

struct BagImportReport {
  std::size_t clouds_on_topic = 0;   ///< messages of the cloud topic
  std::size_t clouds_in_range = 0;   ///< with a header stamp in [start, end]
  std::size_t skipped_every = 0;
  std::size_t skipped_no_pose = 0;
  std::size_t skipped_motion = 0;
  std::size_t written = 0;
  std::size_t points_written = 0;
  std::size_t points_non_finite = 0;  ///< dropped NaN points (organised clouds)
  std::vector<std::string> notes;     ///< what the user should know (e.g. a frame taken as the sensor's)
};

/** Imports \p bag_path (bag_reader.h) into \p out_dir. \p progress (may be empty) gets the cloud messages read so far
 *  and the topic's total. \throws InvalidInputError (no such topic: the message lists the bag's topics; a topic of
 *  another type; frames /tf does not connect; no pose for any cloud of the range), FormatError (a corrupt bag or
 *  message), IOError. */
BagImportReport importBag(const std::string& bag_path, const std::string& out_dir, const BagImportOptions& params,
                          const std::function<void(std::size_t, std::size_t)>& progress = nullptr);

}  // namespace bags
}  // namespace pcl_hfl
