// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file point_cloud2.h The points of a sensor_msgs/PointCloud2 in any field layout, for ROS 1 and ROS 2 bags alike:
 *  x y z as FLOAT32 or FLOAT64 at any offset, records padded beyond their fields (point_step, row_step), either byte
 *  order (is_bigendian), organised clouds (height > 1) whose NaN points are dropped, and the per-point fields the
 *  sequence layout keeps: intensity, time and ring (Velodyne, Ouster, Livox, Hesai drivers' layouts;
 *  docs/rosbags.md). */
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <pcl_hfl/bags/ros_messages.h>
#include <pcl_hfl/io/pcd_writer.h>
#include <pcl_hfl/point_matrix.h>

namespace pcl_hfl {
namespace bags {

/** The finite points of a cloud, in message order, with the fields it has (empty vectors where it has none). */
struct DecodedCloud {
  PointMatrix points;
  std::vector<float> intensity;   ///< `intensity` (else `reflectivity`), any numeric type, as float
  std::vector<float> time;        ///< seconds after the header stamp (see decodePointCloud2)
  std::vector<std::uint8_t> ring; ///< `ring` (else Livox `line`), kept when every value fits 0..255
  std::size_t num_in_message = 0;  ///< width x height
  std::size_t num_non_finite = 0;  ///< dropped points with a NaN/Inf coordinate (organised clouds' empty returns)

  /** The fields to write with the points (intensity, `t` = time, `label` = ring), pointing into this cloud. */
  io::PcdPointFields pcdFields() const;
};

/** Decodes the points of \p cloud. The per-point time is the first of the fields `t`, `time`, `timestamp`,
 *  `offset_time`, `time_offset`, read as drivers write it: an integer type is nanoseconds after the header stamp
 *  (Ouster `t`, Livox `offset_time`), FLOAT32 seconds after it (Velodyne `time`), FLOAT64 seconds after it unless
 *  it is an absolute time: above 1e14 absolute nanoseconds (Livox `timestamp`), above 1e8 absolute seconds (Hesai,
 *  RoboSense `timestamp`), which are made relative to the header stamp.
 *  \throws FormatError: no x, y or z field, x y z not FLOAT32/FLOAT64, a field outside point_step, a row_step shorter
 *  than width * point_step, data shorter than the layout needs (width * height * point_step for packed rows). */
DecodedCloud decodePointCloud2(const PointCloud2& cloud);

}  // namespace bags
}  // namespace pcl_hfl
