// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/bags/bag_import.h>

#include <cmath>
#include <cstdio>
#include <memory>

#include <pcl_hfl/bags/bag_reader.h>
#include <pcl_hfl/bags/point_cloud2.h>
#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/exceptions.h>

#include "io/reader_guard.h"

namespace pcl_hfl {
namespace bags {
namespace {

// Clouds are selected by header stamp, messages read by record time: a window this much wider catches every cloud
// whose stamp is in range (drivers stamp a scan at its start, the recorder receives it after the scan and transport).
constexpr std::int64_t kRecordMarginNs = 5'000'000'000;

bool hasTopic(const BagReader& bag, const std::string& name, const std::string& type) {
  for (const auto& t : bag.getTopics())
    if (t.name == name && t.type == type) return true;
  return false;
}

std::string seconds(double s) {
  char b[32];
  std::snprintf(b, sizeof b, "%.3f", s);
  return b;
}

}  // namespace

void BagImportOptions::validate() const {
  if (cloud_topic.empty()) throw InvalidInputError("no cloud topic given");
  if (pose_source == PoseSource::kOdometry && odometry_topic.empty())
    throw InvalidInputError("poses from odometry need an odometry topic");
  if (pose_source == PoseSource::kTransforms && world_frame.empty())
    throw InvalidInputError("poses from /tf need the world frame");
  if (every == 0) throw InvalidInputError("every must be at least 1");
  if (!(min_motion >= 0.0) || !(start >= 0.0) || !(end >= start))
    throw InvalidInputError("min_motion and start must be >= 0 and end >= start");
  if (!(lookup.max_gap >= 0.0) || !(lookup.tolerance >= 0.0))
    throw InvalidInputError("the pose lookup's gap and tolerance must be >= 0");
}

BagImportReport importBag(const std::string& bag_path, const std::string& out_dir, const BagImportOptions& params,
                          const std::function<void(std::size_t, std::size_t)>& progress) {
  params.validate();
  const BagReader::Ptr bag = openBag(bag_path);
  const TopicInfo clouds = bag->requireTopic(params.cloud_topic, kPointCloud2Type);
  std::int64_t first = 0, last = 0;
  bag->getTimeRange(&first, &last);
  const std::int64_t begin = first + std::llround(params.start * 1e9);
  const std::int64_t end = std::isfinite(params.end) && params.end * 1e9 < 9e18 ? first + std::llround(params.end * 1e9)
                                                                                : BagReader::kEnd;
  const auto sinceStart = [&](std::int64_t ns) { return static_cast<double>(ns - first) * 1e-9; };

  // The poses first (small messages), then the clouds, one at a time.
  BagImportReport report;
  PoseTrack odometry;
  std::string odometry_child;
  TransformBuffer tf;
  std::vector<std::string> pose_topics;
  if (params.pose_source == PoseSource::kOdometry) {
    bag->requireTopic(params.odometry_topic, kOdometryType);
    pose_topics.push_back(params.odometry_topic);
  } else if (params.pose_source == PoseSource::kTransforms) {
    bag->requireTopic(params.tf_topic, kTfMessageType);
  }
  if (params.pose_source != PoseSource::kIdentity) {
    if (params.pose_source == PoseSource::kTransforms) pose_topics.push_back(params.tf_topic);
    if (params.tf_static_topic != params.tf_topic && hasTopic(*bag, params.tf_static_topic, kTfMessageType))
      pose_topics.push_back(params.tf_static_topic);
    bag->readMessages(pose_topics, [&](const BagMessage& m) {
      if (*m.topic == params.odometry_topic) {
        const Odometry o = decodeOdometry(m.data, m.size, m.serialization);
        if (odometry_child.empty()) odometry_child = o.child_frame_id;
        odometry.add(o.stamp_ns, o.pose);
        return;
      }
      const bool is_static = *m.topic == params.tf_static_topic;
      for (const auto& t : decodeTfMessage(m.data, m.size, m.serialization)) tf.add(t, is_static);
    });
    if (params.pose_source == PoseSource::kOdometry && odometry.empty())
      throw InvalidInputError("odometry topic " + io::clipped(params.odometry_topic, 60) + " of '" + bag_path +
                              "' holds no message");
  }

  std::unique_ptr<datasets::SequenceWriter> writer;
  Eigen::Vector3d last_kept = Eigen::Vector3d::Zero();
  std::size_t seen = 0;
  std::int64_t first_cloud = 0, last_cloud = 0;
  bool checked_frames = false;
  const std::int64_t read_begin = begin > BagReader::kBeginning + kRecordMarginNs ? begin - kRecordMarginNs : begin;
  const std::int64_t read_end = end < BagReader::kEnd - kRecordMarginNs ? end + kRecordMarginNs : end;
  bag->readMessages({params.cloud_topic}, [&](const BagMessage& m) {
    if (progress) progress(++seen, static_cast<std::size_t>(clouds.messages));
    ++report.clouds_on_topic;
    const PointCloud2 msg = decodePointCloud2Message(m.data, m.size, m.serialization);
    if (msg.stamp_ns < begin || msg.stamp_ns > end) return;
    if (report.clouds_in_range++ % params.every != 0) {
      ++report.skipped_every;
      return;
    }
    if (report.clouds_in_range == 1) first_cloud = msg.stamp_ns;
    last_cloud = msg.stamp_ns;
    const std::string sensor = params.sensor_frame.empty() ? msg.frame_id : params.sensor_frame;
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    bool posed = true;
    if (params.pose_source == PoseSource::kOdometry) {
      posed = odometry.lookup(msg.stamp_ns, params.lookup, &pose);
      if (posed && !odometry_child.empty() && sensor != odometry_child) {
        Eigen::Isometry3d child_T_sensor;
        if (tf.connected(odometry_child, sensor)) {
          posed = tf.lookup(odometry_child, sensor, msg.stamp_ns, params.lookup, &child_T_sensor);
          pose = pose * child_T_sensor;
        } else if (!checked_frames) {
          report.notes.push_back("the odometry's child frame '" + io::clipped(odometry_child, 60) +
                                 "' is not the cloud frame '" + io::clipped(sensor, 60) + "' and " +
                                 params.tf_static_topic + " does not connect them: clouds take the odometry pose");
        }
      }
    } else if (params.pose_source == PoseSource::kTransforms) {
      if (!checked_frames && !tf.connected(params.world_frame, sensor))
        throw InvalidInputError(params.tf_topic + " and " + params.tf_static_topic + " of '" + bag_path +
                                "' do not connect '" + io::clipped(params.world_frame, 60) + "' and '" +
                                io::clipped(sensor, 60) + "' (frames: " + tf.describeFrames() + ")");
      posed = tf.lookup(params.world_frame, sensor, msg.stamp_ns, params.lookup, &pose);
    }
    checked_frames = true;
    if (!posed) {
      ++report.skipped_no_pose;
      return;
    }
    if (writer && params.min_motion > 0.0 && (pose.translation() - last_kept).norm() < params.min_motion) {
      ++report.skipped_motion;
      return;
    }
    const DecodedCloud cloud = decodePointCloud2(msg);
    if (!writer) writer = std::make_unique<datasets::SequenceWriter>(out_dir, datasets::SequenceLayout::kSequence);
    writer->add(cloud.points, pose, toSeconds(msg.stamp_ns), cloud.pcdFields());
    last_kept = pose.translation();
    ++report.written;
    report.points_written += static_cast<std::size_t>(cloud.points.rows());
    report.points_non_finite += cloud.num_non_finite;
  }, read_begin, read_end);

  if (!writer) {
    const std::string range = "[" + seconds(params.start) + ", " + (std::isfinite(params.end) ? seconds(params.end) : "end") +
                              "] s after the bag's start";
    if (report.clouds_in_range == 0)
      throw InvalidInputError("topic " + io::clipped(params.cloud_topic, 60) + " of '" + bag_path + "' has no cloud in " +
                              range + " (the bag spans " + seconds(sinceStart(last)) + " s)");
    std::string coverage = params.pose_source == PoseSource::kOdometry
                               ? "odometry on " + io::clipped(params.odometry_topic, 60) + " spans " +
                                     seconds(sinceStart(odometry.front())) + ".." + seconds(sinceStart(odometry.back())) + " s"
                               : params.tf_topic + " has no chain '" + io::clipped(params.world_frame, 60) +
                                     "' -> sensor near those stamps";
    throw InvalidInputError("no pose for the clouds of " + io::clipped(params.cloud_topic, 60) + " in " + range +
                            " (clouds at " + seconds(sinceStart(first_cloud)) + ".." + seconds(sinceStart(last_cloud)) +
                            " s; " + coverage + ")");
  }
  writer->finish();
  return report;
}

}  // namespace bags
}  // namespace pcl_hfl
