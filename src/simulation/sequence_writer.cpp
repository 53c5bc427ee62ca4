#include <pcl_hfl/simulation/sequence_writer.h>

#include <cstdio>
#include <cstring>
#include <filesystem>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/simulation/pcd_output.h>

namespace pcl_hfl {
namespace simulation {

namespace {
void makeDirectory(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw IOError("cannot create '" + dir + "': " + ec.message());
}

std::string scanName(std::size_t index, const char* extension) {
  char name[32];
  std::snprintf(name, sizeof(name), "%06zu%s", index, extension);
  return name;
}
}  // namespace

SequenceWriter::SequenceWriter(const std::string& run_dir, const std::string& labels_dir, bool point_times,
                               double time_origin)
    : dir_(run_dir), labels_dir_(labels_dir), point_times_(point_times), time_origin_(time_origin) {
  makeDirectory(dir_ + "/scans");
  if (!labels_dir_.empty()) makeDirectory(labels_dir_);
}

std::string SequenceWriter::poseLine(const Eigen::Isometry3d& pose) {
  std::string line;
  char number[40];
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) {
      std::snprintf(number, sizeof(number), "%.12g", pose.matrix()(r, c) == 0.0 ? 0.0 : pose.matrix()(r, c));
      if (!line.empty()) line += ' ';
      line += number;
    }
  return line;
}

void SequenceWriter::write(const Scan& scan) {
  const std::size_t n = scan.points.size(), fields = point_times_ ? 5 : 4;
  std::vector<float> records(n * fields);
  std::vector<std::uint8_t> labels(labels_dir_.empty() ? 0 : n);
  for (std::size_t i = 0; i < n; ++i) {
    const ScanPoint& p = scan.points[i];
    float* r = &records[i * fields];
    r[0] = p.position.x();
    r[1] = p.position.y();
    r[2] = p.position.z();
    r[3] = p.intensity;
    if (point_times_) r[4] = p.time;
    if (!labels.empty()) labels[i] = static_cast<std::uint8_t>(p.label);
  }
  std::vector<PcdField> layout = {{"x"}, {"y"}, {"z"}, {"intensity"}};
  if (point_times_) layout.push_back({"t"});
  writeBinaryPcd(dir_ + "/scans/" + scanName(scans_, ".pcd"), layout, records.data(), n);
  if (!labels_dir_.empty()) writeLabels(labels_dir_ + "/" + scanName(scans_, ".labels"), labels);
  poses_ += poseLine(scan.pose) + "\n";
  char t[48];
  std::snprintf(t, sizeof(t), "%.6f\n", time_origin_ + scan.time);
  times_ += t;
  ++scans_;
  points_ += n;
}

void SequenceWriter::finish(const std::string& run_json) {
  io::writeFileAtomically(dir_ + "/poses.txt", poses_);
  io::writeFileAtomically(dir_ + "/times.txt", times_);
  io::writeFileAtomically(dir_ + "/run.json", run_json);
}

}  // namespace simulation
}  // namespace pcl_hfl
