// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/retrieval/match_report.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>

#include <cstdio>
#include <ostream>

#include <nlohmann/json.hpp>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace retrieval {

std::vector<QueryResult> queryIndex(const DescriptorIndex& index, const io::DescriptorSet& queries, int k,
                                    float max_distance) {
  queries.validate();
  if (queries.descriptor_size != index.getDescriptorSize())
    throw InvalidInputError("dimension mismatch: index has " + std::to_string(index.getDescriptorSize()) +
                            ", queries have " + std::to_string(queries.descriptor_size));
  if (queries.model != index.getModel())
    throw InvalidInputError("model mismatch: index [" + index.getModel().toString() + "] vs queries [" +
                            queries.model.toString() + "]");
  const auto found = index.search(queries.data.data(), queries.size(), k);
  std::vector<QueryResult> out(queries.size());
  for (std::size_t q = 0; q < queries.size(); ++q) {
    out[q].query = queries.names[q];
    for (const auto& m : found[q])
      if (m.distance <= max_distance) out[q].matches.push_back(m);
  }
  return out;
}

namespace {

// The shortest text that reads back to the same value, as the JSON writer prints numbers (-3.86624, not
// -3.8662399999999999).
template <typename T>
std::string shortest(T v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, r.ptr);
}

// x y z roll pitch yaw (metres, degrees) of a rigid transform, ZYX Euler angles as pcl::getEulerAngles gives them.
std::array<double, 6> xyzRpy(const Eigen::Matrix4d& t) {
  const Eigen::Matrix3d r = t.topLeftCorner<3, 3>();
  const double deg = 180.0 / M_PI;
  return {t(0, 3), t(1, 3), t(2, 3), std::atan2(r(2, 1), r(2, 2)) * deg,
          std::asin(std::max(-1.0, std::min(1.0, -r(2, 0)))) * deg, std::atan2(r(1, 0), r(0, 0)) * deg};
}

bool anyChecks(const std::vector<QueryResult>& results) {
  for (const auto& r : results)
    if (!r.checks.empty()) return true;
  return false;
}

}  // namespace

std::optional<Eigen::Isometry3d> worldTQuery(const DescriptorIndex& index, const Match& match, const MatchCheck& check) {
  if (!check.verified) return std::nullopt;
  const auto p = index.getPosition(match.id);
  if (!p || !p->has_orientation) return std::nullopt;
  Eigen::Isometry3d candidate_T_query;
  candidate_T_query.matrix() = check.candidate_T_query;
  return toIsometry(*p) * candidate_T_query;
}

std::optional<Localization> localize(const DescriptorIndex& index, const QueryResult& result) {
  for (std::size_t i = 0; i < result.checks.size() && i < result.matches.size(); ++i)
    if (const auto pose = worldTQuery(index, result.matches[i], result.checks[i])) {
      Localization l;
      l.rank = i;
      l.world_T_query = *pose;
      return l;
    }
  return std::nullopt;
}

std::size_t writeLocalizationTum(std::ostream& out, const DescriptorIndex& index,
                                 const std::vector<QueryResult>& results, const std::vector<double>& times) {
  if (times.size() != results.size())
    throw InvalidInputError(std::to_string(times.size()) + " times for " + std::to_string(results.size()) + " queries");
  std::size_t written = 0;
  char line[512];
  for (std::size_t i = 0; i < results.size(); ++i) {
    const auto l = localize(index, results[i]);
    if (!l) continue;
    const Eigen::Vector3d t = l->world_T_query.translation();
    const Eigen::Quaterniond q(l->world_T_query.rotation());
    std::snprintf(line, sizeof line, "%.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", times[i], t.x(), t.y(), t.z(),
                  q.x(), q.y(), q.z(), q.w());
    out << line;
    ++written;
  }
  return written;
}

void writeMatchesTsv(std::ostream& out, const DescriptorIndex& index, const std::vector<QueryResult>& results) {
  const bool verified = anyChecks(results);
  out << "query\trank\tname\tdistance\tx\ty\tz"
      << (verified ? "\tverified\tfitness\trmse\ttx\tty\ttz\troll\tpitch\tyaw\trank_before"
                     "\tworld_tx\tworld_ty\tworld_tz\tworld_qx\tworld_qy\tworld_qz\tworld_qw"
                   : "")
      << '\n';
  for (const auto& r : results)
    for (std::size_t i = 0; i < r.matches.size(); ++i) {
      const Match& m = r.matches[i];
      out << r.query << '\t' << i + 1 << '\t' << index.getName(m.id) << '\t' << shortest(m.distance);
      if (const auto p = index.getPosition(m.id))
        out << '\t' << shortest(p->x) << '\t' << shortest(p->y) << '\t' << (p->has_z ? shortest(p->z) : "");
      else
        out << "\t\t\t";
      if (verified) {
        if (i < r.checks.size()) {
          const MatchCheck& c = r.checks[i];
          out << '\t' << (c.verified ? 1 : 0) << '\t' << shortest(c.fitness) << '\t' << shortest(c.rmse);
          for (double v : xyzRpy(c.candidate_T_query)) out << '\t' << shortest(v);
          out << '\t' << c.rank_before + 1;
          if (const auto w = worldTQuery(index, m, c)) {
            const Eigen::Quaterniond q(w->rotation());
            for (double v : {w->translation().x(), w->translation().y(), w->translation().z(), q.x(), q.y(), q.z(),
                             q.w()})
              out << '\t' << shortest(v);
          } else {
            out << "\t\t\t\t\t\t\t";
          }
        } else {
          out << std::string(17, '\t');
        }
      }
      out << '\n';
    }
}

void writeMatchesJson(std::ostream& out, const DescriptorIndex& index, const std::vector<QueryResult>& results) {
  nlohmann::json all = nlohmann::json::array();
  for (const auto& r : results) {
    nlohmann::json matches = nlohmann::json::array();
    for (std::size_t i = 0; i < r.matches.size(); ++i) {
      nlohmann::json m{{"rank", i + 1}, {"name", index.getName(r.matches[i].id)},
                       {"distance", r.matches[i].distance}};
      if (const auto p = index.getPosition(r.matches[i].id)) {
        m["position"] = {{"x", p->x}, {"y", p->y}};
        if (p->has_z) m["position"]["z"] = p->z;
        if (p->has_orientation) m["position"]["q"] = {p->qx, p->qy, p->qz, p->qw};
      }
      if (i < r.checks.size()) {
        const MatchCheck& c = r.checks[i];
        std::vector<double> pose;
        for (int row = 0; row < 4; ++row)
          for (int col = 0; col < 4; ++col) pose.push_back(c.candidate_T_query(row, col));
        const auto x = xyzRpy(c.candidate_T_query);
        m["verification"] = {{"verified", c.verified},
                             {"fitness", c.fitness},
                             {"rmse", std::isfinite(c.rmse) ? nlohmann::json(c.rmse) : nlohmann::json(nullptr)},
                             {"rank_before", c.rank_before + 1},
                             {"candidate_T_query", pose},
                             {"xyz_rpy", std::vector<double>(x.begin(), x.end())}};
        if (const auto w = worldTQuery(index, r.matches[i], c)) {
          std::vector<double> world;
          for (int row = 0; row < 4; ++row)
            for (int col = 0; col < 4; ++col) world.push_back(w->matrix()(row, col));
          m["verification"]["world_T_query"] = world;
        }
      }
      matches.push_back(std::move(m));
    }
    all.push_back({{"query", r.query}, {"matches", std::move(matches)}});
  }
  out << all.dump(2) << '\n';
}

}  // namespace retrieval
}  // namespace pcl_hfl
