#pragma once
/** \file sequence_writer.h Writes one ground run in the layout the MulRan / Wild-Places readers take:
 *  scans/NNNNNN.pcd (binary, x y z intensity [t], sensor frame), poses.txt (KITTI: 12 numbers per line, the top
 *  three rows of map_T_sensor at each scan's reference time), times.txt (seconds, one per scan) and run.json. Scans
 *  stream to disk one by one; poses, times and run.json are written when the run is finished. */
#include <cstdint>
#include <string>
#include <vector>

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
  /** KITTI pose line of \p pose (12 numbers, no newline). */
  static std::string poseLine(const Eigen::Isometry3d& pose);

 private:
  std::string dir_, labels_dir_;
  bool point_times_;
  double time_origin_;
  std::size_t scans_ = 0, points_ = 0;
  std::string poses_, times_;
};

}  // namespace simulation
}  // namespace pcl_hfl
