// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file sequence_writer.h Writes one ground run in the `sequence` layout through the datasets writer
 *  (datasets::SequenceWriter, the one writer of that layout): scans/NNNNNN.pcd (binary, x y z intensity [t], sensor
 *  frame), poses.txt (KITTI: 12 numbers per line, the top three rows of map_T_sensor at each scan's reference time,
 *  17 significant digits), times.txt (seconds, one per scan, 17 significant digits); beside them run.json, and the
 *  per-point material codes in truth/. Scans stream to disk one by one; poses, times and run.json are written when
 *  the run is finished. */
#include <cstdint>
#include <string>

#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/simulation/lidar_simulator.h>

namespace pcl_hfl {
namespace simulation {

class SequenceWriter {
 public:
  /** \p run_dir is created (with scans/); \p labels_dir, when not empty, receives NNNNNN.labels (one material
   *  code per point); \p time_origin is added to scan times in times.txt. \throws IOError. */
  SequenceWriter(const std::string& run_dir, const std::string& labels_dir, bool point_times, double time_origin);

  /** Writes the next scan. \throws IOError. */
  void write(const Scan& scan);
  /** Writes poses.txt, times.txt and run.json (\p run_json: its content). \throws IOError. */
  void finish(const std::string& run_json);

  std::size_t getScans() const { return scans_; }
  std::size_t getPoints() const { return points_; }

 private:
  datasets::SequenceWriter sequence_;
  std::string dir_, labels_dir_;
  bool point_times_;
  double time_origin_;
  std::size_t scans_ = 0, points_ = 0;
};

}  // namespace simulation
}  // namespace pcl_hfl
