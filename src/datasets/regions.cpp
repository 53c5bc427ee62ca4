// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/datasets/regions.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace datasets {
namespace {

bool inList(const std::vector<std::string>& list, const std::string& v) {
  return std::find(list.begin(), list.end(), v) != list.end();
}

double segmentDistance(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0.0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (a + t * ab - p).norm();
}

}  // namespace

Region Region::parse(const std::string& text) {
  std::vector<std::string> fields;
  std::stringstream ss(text);
  for (std::string f; std::getline(ss, f, ',');) fields.push_back(f);
  const auto bad = [&](const std::string& why) {
    return InvalidInputError("region '" + text + "': " + why +
                             " (box,xmin,ymin,xmax,ymax | circle,x,y,r | polygon,x1,y1,x2,y2,x3,y3,...)");
  };
  if (fields.empty()) throw bad("empty");
  std::vector<double> v;
  for (std::size_t i = 1; i < fields.size(); ++i) {
    char* end = nullptr;
    const double d = std::strtod(fields[i].c_str(), &end);
    if (fields[i].empty() || *end != '\0' || !std::isfinite(d)) throw bad("'" + fields[i] + "' is not a number");
    v.push_back(d);
  }
  if (fields[0] == "box") {
    if (v.size() != 4 || !(v[0] < v[2]) || !(v[1] < v[3])) throw bad("a box needs xmin < xmax, ymin < ymax");
    return box(v[0], v[1], v[2], v[3]);
  }
  if (fields[0] == "circle") {
    if (v.size() != 3 || !(v[2] > 0.0)) throw bad("a circle needs x, y and a positive radius");
    return circle(v[0], v[1], v[2]);
  }
  if (fields[0] == "polygon") {
    if (v.size() < 6 || v.size() % 2) throw bad("a polygon needs at least 3 x,y vertices");
    std::vector<Eigen::Vector2d> vertices;
    for (std::size_t i = 0; i < v.size(); i += 2) vertices.emplace_back(v[i], v[i + 1]);
    return polygon(std::move(vertices));
  }
  throw bad("unknown shape '" + fields[0] + "'");
}

Region Region::box(double xmin, double ymin, double xmax, double ymax) {
  return polygon({{xmin, ymin}, {xmax, ymin}, {xmax, ymax}, {xmin, ymax}});
}

Region Region::polygon(std::vector<Eigen::Vector2d> vertices) {
  if (vertices.size() < 3) throw InvalidInputError("a polygon needs at least 3 vertices");
  Region r;
  r.vertices_ = std::move(vertices);
  return r;
}

Region Region::circle(double x, double y, double radius) {
  if (!(radius > 0.0)) throw InvalidInputError("a circle needs a positive radius");
  Region r;
  r.centre_ = Eigen::Vector2d(x, y);
  r.radius_ = radius;
  return r;
}

bool Region::contains(double x, double y) const { return distance(x, y) == 0.0; }

double Region::distance(double x, double y) const {
  const Eigen::Vector2d p(x, y);
  if (radius_ >= 0.0) return std::max(0.0, (p - centre_).norm() - radius_);
  // Even-odd crossing test, then the distance to the nearest edge.
  bool inside = false;
  double nearest = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0, j = vertices_.size() - 1; i < vertices_.size(); j = i++) {
    const Eigen::Vector2d &a = vertices_[i], &b = vertices_[j];
    if ((a.y() > y) != (b.y() > y) && x < (b.x() - a.x()) * (y - a.y()) / (b.y() - a.y()) + a.x()) inside = !inside;
    nearest = std::min(nearest, segmentDistance(p, a, b));
  }
  return inside || nearest == 0.0 ? 0.0 : nearest;
}

Eigen::Vector4d Region::bounds() const {
  if (radius_ >= 0.0)
    return {centre_.x() - radius_, centre_.y() - radius_, centre_.x() + radius_, centre_.y() + radius_};
  Eigen::Vector4d b(vertices_[0].x(), vertices_[0].y(), vertices_[0].x(), vertices_[0].y());
  for (const auto& v : vertices_) {
    b[0] = std::min(b[0], v.x());
    b[1] = std::min(b[1], v.y());
    b[2] = std::max(b[2], v.x());
    b[3] = std::max(b[3], v.y());
  }
  return b;
}

std::string Region::toString() const {
  std::ostringstream out;
  out.precision(12);
  if (radius_ >= 0.0) {
    out << "circle," << centre_.x() << "," << centre_.y() << "," << radius_;
  } else {
    out << "polygon";
    for (const auto& v : vertices_) out << "," << v.x() << "," << v.y();
  }
  return out.str();
}

std::vector<Region> readRegions(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw IOError("cannot read regions file '" + path + "'");
  std::vector<Region> out;
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    line.erase(std::remove_if(line.begin(), line.end(), [](char c) { return c == ' ' || c == '\t' || c == '\r'; }),
               line.end());
    if (line.empty() || line[0] == '#') continue;
    try {
      out.push_back(Region::parse(line));
    } catch (const InvalidInputError& e) {
      throw InvalidInputError(path + ":" + std::to_string(lineno) + ": " + e.what());
    }
  }
  return out;
}

DatasetSplit splitByRegions(const std::vector<ManifestEntry>& entries, const SplitOptions& o) {
  if (!(o.buffer >= 0.0)) throw InvalidInputError("the region buffer must be >= 0");
  const auto anyContains = [](const std::vector<Region>& regions, const ManifestEntry& e) {
    return std::any_of(regions.begin(), regions.end(), [&](const Region& r) { return r.contains(e.x, e.y); });
  };
  const auto anyOverlaps = [&](const std::vector<Region>& regions, const ManifestEntry& e) {
    return std::any_of(regions.begin(), regions.end(), [&](const Region& r) { return r.overlapsDisc(e.x, e.y, o.buffer); });
  };
  DatasetSplit s;
  for (const auto& entry : entries) {
    ManifestEntry e = entry;
    const bool database_run = o.database_runs.empty() || inList(o.database_runs, e.run);
    const bool query_run = !o.query_runs.empty() ? inList(o.query_runs, e.run)
                                                 : (o.database_runs.empty() || !inList(o.database_runs, e.run));
    const bool in_test = anyContains(o.test_regions, e);
    if (database_run && (in_test || !o.database_inside_regions)) {
      e.split = "database";
      s.database.push_back(e);
    }
    if (query_run && in_test) {
      e.split = "query";
      s.queries.push_back(e);
    }
    if (anyContains(o.val_regions, e) && !anyOverlaps(o.test_regions, e)) {
      e.split = "val";
      s.val.push_back(e);
    } else if (!anyOverlaps(o.test_regions, e) && !anyOverlaps(o.val_regions, e)) {
      e.split = "train";
      s.train.push_back(e);
    } else {
      ++s.excluded;
    }
  }
  return s;
}

}  // namespace datasets
}  // namespace pcl_hfl
