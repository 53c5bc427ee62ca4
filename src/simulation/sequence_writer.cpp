// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/sequence_writer.h>

#include <filesystem>
#include <vector>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/simulation/truth_writer.h>

namespace pcl_hfl {
namespace simulation {

SequenceWriter::SequenceWriter(const std::string& run_dir, const std::string& labels_dir, bool point_times,
                               double time_origin)
    : sequence_(run_dir, datasets::SequenceLayout::kSequence),
      dir_(run_dir),
      labels_dir_(labels_dir),
      point_times_(point_times),
      time_origin_(time_origin) {
  if (labels_dir_.empty()) return;
  std::error_code ec;
  std::filesystem::create_directories(labels_dir_, ec);
  if (ec) throw IOError("cannot create '" + labels_dir_ + "': " + ec.message());
}

void SequenceWriter::write(const Scan& scan) {
  const std::size_t n = scan.points.size();
  PointMatrix points(static_cast<Eigen::Index>(n), 3);
  std::vector<float> intensity(n), time(point_times_ ? n : 0);
  std::vector<std::uint8_t> labels(labels_dir_.empty() ? 0 : n);
  for (std::size_t i = 0; i < n; ++i) {
    const ScanPoint& p = scan.points[i];
    points.row(static_cast<Eigen::Index>(i)) = p.position.transpose();
    intensity[i] = p.intensity;
    if (point_times_) time[i] = p.time;
    if (!labels.empty()) labels[i] = static_cast<std::uint8_t>(p.label);
  }
  io::PcdPointFields fields;
  fields.intensity = &intensity;
  if (point_times_) fields.time = &time;
  const std::string cloud = sequence_.add(points, scan.pose, time_origin_ + scan.time, fields);
  if (!labels_dir_.empty())
    writeLabels(labels_dir_ + "/" + std::filesystem::path(cloud).stem().string() + ".labels", labels);
  ++scans_;
  points_ += n;
}

void SequenceWriter::finish(const std::string& run_json) {
  sequence_.finish();
  io::writeFileAtomically(dir_ + "/run.json", run_json);
}

}  // namespace simulation
}  // namespace pcl_hfl
