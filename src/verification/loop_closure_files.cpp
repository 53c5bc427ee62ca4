// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/verification/loop_closure_files.h>

#include <algorithm>
#include <cstdio>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

#include "visualization/plot.h"

namespace pcl_hfl {
namespace io {

namespace {

// 17 significant digits: a pose reads back as the same doubles.
std::string poseFields(const Eigen::Isometry3d& t) {
  const Eigen::Quaterniond q(t.linear());
  char buf[256];
  std::snprintf(buf, sizeof buf, "%.17g\t%.17g\t%.17g\t%.17g\t%.17g\t%.17g\t%.17g", t.translation().x(),
                t.translation().y(), t.translation().z(), q.x(), q.y(), q.z(), q.w());
  return buf;
}

void checkIds(const std::vector<LoopClosure>& closures, std::size_t keyframes, const std::string& path) {
  for (const LoopClosure& c : closures)
    if (c.query >= keyframes || c.match >= keyframes)
      throw InvalidInputError("'" + path + "': a closure names keyframe " + std::to_string(std::max(c.query, c.match)) +
                              " of " + std::to_string(keyframes));
}

}  // namespace

void writeLoopClosuresTsv(const std::string& path, const std::vector<LoopClosure>& closures,
                          const std::vector<std::string>& names) {
  checkIds(closures, names.size(), path);
  std::string out = "query\tmatch\tquery_id\tmatch_id\tdistance\tfitness\trmse\tx\ty\tz\tqx\tqy\tqz\tqw\n";
  for (const LoopClosure& c : closures) {
    char buf[128];
    std::snprintf(buf, sizeof buf, "\t%zu\t%zu\t%.9g\t%.6g\t%.6g\t", c.query, c.match, c.distance,
                  c.verification.fitness, c.verification.rmse);
    out += names[c.query] + "\t" + names[c.match] + buf +
           poseFields(Eigen::Isometry3d(c.verification.candidate_T_query)) + "\n";
  }
  writeFileAtomically(path, out);
}

void writeLoopClosuresG2o(const std::string& path, const std::vector<LoopClosure>& closures,
                          const std::vector<Eigen::Isometry3d>& poses) {
  if (!poses.empty()) checkIds(closures, poses.size(), path);
  std::string out;
  for (std::size_t i = 0; i < poses.size(); ++i)
    out += "VERTEX_SE3:QUAT " + std::to_string(i) + "\t" + poseFields(poses[i]) + "\n";
  // g2o's error of an SE3 edge is (translation, quaternion vector part) of measurement^-1 * estimate: the vector
  // part is half the rotation vector, so the rotation rows and columns of the information double.
  Eigen::Matrix<double, 6, 6> scale = Eigen::Matrix<double, 6, 6>::Identity();
  scale.bottomRightCorner<3, 3>() *= 2.0;
  for (const LoopClosure& c : closures) {
    const Eigen::Matrix<double, 6, 6> info = scale * c.verification.information * scale;
    out += "EDGE_SE3:QUAT " + std::to_string(c.match) + " " + std::to_string(c.query) + "\t" +
           poseFields(Eigen::Isometry3d(c.verification.candidate_T_query));
    char buf[32];
    for (int r = 0; r < 6; ++r)
      for (int k = r; k < 6; ++k) {
        std::snprintf(buf, sizeof buf, " %.9g", info(r, k));
        out += buf;
      }
    out += "\n";
  }
  writeFileAtomically(path, out);
}

void writeLoopClosureMap(const std::string& path, const std::vector<LoopClosure>& closures,
                         const std::vector<Eigen::Isometry3d>& poses, const std::vector<bool>& correct,
                         const std::string& title) {
  if (poses.empty()) throw InvalidInputError("'" + path + "': a map of loop closures needs the keyframes' poses");
  checkIds(closures, poses.size(), path);
  if (!correct.empty() && correct.size() != closures.size())
    throw InvalidInputError("'" + path + "': " + std::to_string(correct.size()) + " scores for " +
                            std::to_string(closures.size()) + " closures");
  using visualization::PlotSeries;
  using visualization::Rgb;
  PlotSeries trajectory{"trajectory", Rgb{150, 150, 150}, {}, false, false, true, false, 1};
  PlotSeries right{"closure, pose right", Rgb{44, 160, 44}, {}, false, false, true, true};
  PlotSeries wrong{"closure, pose wrong", Rgb{214, 39, 40}, {}, false, false, true, true};
  PlotSeries unscored{"closure", Rgb{31, 119, 180}, {}, false, false, true, true};
  for (const auto& p : poses) trajectory.points.push_back({p.translation().x(), p.translation().y()});
  for (std::size_t c = 0; c < closures.size(); ++c) {
    PlotSeries& s = correct.empty() ? unscored : correct[c] ? right : wrong;
    for (const std::size_t k : {closures[c].query, closures[c].match})
      s.points.push_back({poses[k].translation().x(), poses[k].translation().y()});
  }
  visualization::PlotSpec plot = visualization::mapPlot(title.empty() ? "LOOP CLOSURES" : title, trajectory.points);
  plot.series = {trajectory};
  for (PlotSeries* s : {&right, &wrong, &unscored})
    if (!s->points.empty()) plot.series.push_back(*s);
  writeFileAtomically(path, visualization::renderPlot(plot));
}

}  // namespace io
}  // namespace pcl_hfl
