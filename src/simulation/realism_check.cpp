// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/realism_check.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include <nlohmann/json.hpp>

#include <pcl_hfl/simulation/world_reader.h>

namespace pcl_hfl {
namespace simulation {

namespace {
using Points = WorldReader::Points;
constexpr double kPairVoxel = 0.25;          // submaps are thinned to this before overlap search
constexpr std::size_t kMaxQueries = 20000;  // query points per overlap figure
constexpr std::size_t kDensityScans = 40;   // scans sampled per run for points/scan and density by range
const double kNaN = std::numeric_limits<double>::quiet_NaN();

/** The first point of every occupied voxel, in input order. */
Points voxelThin(const Points& in, double size) {
  std::unordered_set<std::uint64_t> seen;
  seen.reserve(in.size());
  Points out;
  for (const auto& p : in) {
    const auto q = [&](float v) { return static_cast<std::uint64_t>(static_cast<std::int64_t>(std::floor(v / size)) & 0x1FFFFF); };
    if (seen.insert(q(p.x()) | (q(p.y()) << 21) | (q(p.z()) << 42)).second) out.push_back(p);
  }
  return out;
}

Points nonGround(const Points& in, const Terrain& terrain, double height) {
  Points out;
  for (const auto& p : in)
    if (p.z() - terrain.getHeight(p.x(), p.y()) > height) out.push_back(p);
  return out;
}

/** Points hashed into cells of the query distance: "is there a point within d" looks at 27 cells. Exact, and much
 *  cheaper than a kd-tree per submap for this one fixed-radius question. */
class RadiusGrid {
 public:
  RadiusGrid(const Points& points, double distance) : d_(distance) {
    cells_.reserve(points.size());
    for (const auto& p : points) cells_[key(cell(p.x()), cell(p.y()), cell(p.z()))].push_back(p);
  }
  bool hasNeighbour(const Eigen::Vector3f& q) const {
    const std::int64_t cx = cell(q.x()), cy = cell(q.y()), cz = cell(q.z());
    const float d2 = static_cast<float>(d_ * d_);
    for (std::int64_t i = cx - 1; i <= cx + 1; ++i)
      for (std::int64_t j = cy - 1; j <= cy + 1; ++j)
        for (std::int64_t k = cz - 1; k <= cz + 1; ++k) {
          const auto it = cells_.find(key(i, j, k));
          if (it == cells_.end()) continue;
          for (const auto& p : it->second)
            if ((p - q).squaredNorm() <= d2) return true;
        }
    return false;
  }

 private:
  std::int64_t cell(float v) const { return static_cast<std::int64_t>(std::floor(v / d_)); }
  static std::uint64_t key(std::int64_t i, std::int64_t j, std::int64_t k) {
    return (static_cast<std::uint64_t>(i) & 0x1FFFFF) | ((static_cast<std::uint64_t>(j) & 0x1FFFFF) << 21) |
           ((static_cast<std::uint64_t>(k) & 0x1FFFFF) << 42);
  }
  double d_;
  std::unordered_map<std::uint64_t, Points> cells_;
};

/** Fraction of (a subsample of) \p query with a point of \p reference within \p distance. */
double overlap(const Points& query, const Points& reference, double distance) {
  if (query.empty()) return kNaN;
  if (reference.empty()) return 0.0;
  const RadiusGrid grid(reference, distance);
  const std::size_t step = std::max<std::size_t>(1, query.size() / kMaxQueries);
  std::size_t hits = 0, tried = 0;
  for (std::size_t i = 0; i < query.size(); i += step, ++tried) hits += grid.hasNeighbour(query[i]);
  return static_cast<double>(hits) / tried;
}

struct Submap {
  Eigen::Vector2d centre;
  Points thin, thin_nonground;
};

double mean(const std::vector<double>& v) {
  if (v.empty()) return kNaN;
  double s = 0;
  for (double x : v) s += x;
  return s / v.size();
}

std::string fixed(double v, int digits) {
  if (std::isnan(v)) return "n/a";
  char s[48];
  std::snprintf(s, sizeof(s), "%.*f", digits, v);
  return s;
}
}  // namespace

RealismFigures RealismCheck::compute(const std::string& world_dir) const {
  const RealismOptions& o = options_;
  const WorldReader reader(world_dir);
  const Terrain& terrain = reader.getTerrain();
  RealismFigures fig;
  fig.range_bin = o.range_bin;
  const bool aerial = !reader.getTiles().empty();
  if (aerial) {
    double area = 0.0;
    for (const auto& t : reader.getTiles()) area += t.bounds.volume();
    fig.aerial_points = reader.aerialPoints();
    fig.aerial_density = fig.aerial_points / std::max(1.0, area);
  }
  const auto& runs = reader.getRuns();
  std::vector<std::vector<Submap>> submaps(runs.size());
  std::vector<double> aerial_raw, aerial_vox;
  for (std::size_t r = 0; r < runs.size(); ++r) {
    const auto& times = runs[r].times;
    RealismFigures::Run run;
    run.name = runs[r].name;
    run.scans = times.size();

    // Points per scan and density by range from evenly spread scans (their own frame: the sensor's).
    const auto bins = static_cast<std::size_t>(std::ceil(250.0 / o.range_bin));
    std::vector<double> counts(bins, 0.0);
    const std::size_t sampled = std::min(kDensityScans, times.size());
    std::size_t points = 0;
    for (std::size_t k = 0; k < sampled; ++k) {
      const Points scan = reader.loadScan(r, k * times.size() / sampled);
      points += scan.size();
      for (const auto& p : scan) {
        const auto bin = static_cast<std::size_t>(p.head<2>().norm() / o.range_bin);
        if (bin < bins) counts[bin] += 1.0;
      }
    }
    run.points_per_scan = sampled ? static_cast<double>(points) / sampled : kNaN;
    for (std::size_t b = 0; b < bins && sampled; ++b) {
      const double r0 = b * o.range_bin, r1 = r0 + o.range_bin;
      run.density_by_range.push_back(counts[b] / (3.141592653589793 * (r1 * r1 - r0 * r0)) / sampled);
    }
    while (!run.density_by_range.empty() && run.density_by_range.back() == 0.0) run.density_by_range.pop_back();

    // Submaps of `window` seconds every `submap_spacing` seconds, at most max_submaps of them, evenly spread.
    std::vector<double> centres;
    if (!times.empty())
      for (double t = times.front() + o.window / 2; t + o.window / 2 <= times.back() + 1e-9; t += o.submap_spacing)
        centres.push_back(t);
    const std::size_t picked = std::min(o.max_submaps, centres.size());
    std::vector<double> raw, vox, ov, ov_ng;
    for (std::size_t k = 0; k < picked; ++k) {
      Submap s;
      const Points sub = reader.aggregate(r, centres[k * centres.size() / picked], o.window, o.submap_radius, &s.centre);
      const Points ng = nonGround(sub, terrain, o.ground_height);
      raw.push_back(static_cast<double>(sub.size()));
      vox.push_back(static_cast<double>(voxelThin(ng, o.voxel).size()));
      s.thin = voxelThin(sub, kPairVoxel);
      s.thin_nonground = voxelThin(ng, kPairVoxel);
      if (aerial) {
        const Points air = reader.aerialDisc(s.centre, o.submap_radius + 2.0);
        const Points air_thin = voxelThin(air, kPairVoxel);
        ov.push_back(overlap(s.thin, air_thin, o.overlap_distance));
        ov_ng.push_back(overlap(s.thin_nonground, air_thin, o.overlap_distance));
        const Points air_sub = WorldReader::cropDisc(air, s.centre, o.submap_radius);
        aerial_raw.push_back(static_cast<double>(air_sub.size()));
        aerial_vox.push_back(static_cast<double>(voxelThin(nonGround(air_sub, terrain, o.ground_height), o.voxel).size()));
      }
      submaps[r].push_back(std::move(s));
    }
    run.submaps = picked;
    run.submap_points = mean(raw);
    run.submap_voxels_nonground = mean(vox);
    run.overlap_aerial = aerial ? mean(ov) : kNaN;
    run.overlap_aerial_nonground = aerial ? mean(ov_ng) : kNaN;
    fig.runs.push_back(run);
  }
  fig.aerial_submap_points = mean(aerial_raw);
  fig.aerial_submap_voxels_nonground = mean(aerial_vox);

  // Ground runs against each other: each submap of run a against run b's submap at b's nearest pose.
  for (std::size_t a = 0; a < submaps.size(); ++a)
    for (std::size_t b = a + 1; b < submaps.size(); ++b) {
      RealismFigures::Pair pair;
      pair.a = runs[a].name;
      pair.b = runs[b].name;
      std::vector<double> ov, ov_ng;
      const auto& poses = runs[b].poses;
      for (const auto& sa : submaps[a]) {
        std::size_t best = poses.size();
        double best_d = o.revisit_distance;
        for (std::size_t i = 0; i < poses.size(); ++i) {
          const double d = (poses[i].translation().head<2>() - sa.centre).norm();
          if (d <= best_d) best_d = d, best = i;
        }
        if (best == poses.size()) continue;
        const Points sub = reader.aggregate(b, runs[b].times[best], o.window, o.submap_radius);
        ov.push_back(overlap(sa.thin, voxelThin(sub, kPairVoxel), o.overlap_distance));
        ov_ng.push_back(overlap(sa.thin_nonground, voxelThin(nonGround(sub, terrain, o.ground_height), kPairVoxel),
                                o.overlap_distance));
      }
      pair.submaps = ov.size();
      pair.overlap = mean(ov);
      pair.overlap_nonground = mean(ov_ng);
      fig.pairs.push_back(pair);
    }
  return fig;
}

std::string RealismFigures::toText() const {
  std::ostringstream os;
  for (const auto& r : runs) {
    os << r.name << ": " << r.scans << " scans, " << fixed(r.points_per_scan, 0) << " points/scan; " << r.submaps
       << " submaps (30 m, 2 s): " << fixed(r.submap_points, 0) << " points, " << fixed(r.submap_voxels_nonground, 0)
       << " non-ground 0.8 m voxels; ground->aerial overlap within 1 m: " << fixed(r.overlap_aerial, 3)
       << " (non-ground " << fixed(r.overlap_aerial_nonground, 3) << ")\n  density by range (points/m^2/scan, "
       << fixed(range_bin, 0) << " m bins):";
    for (double d : r.density_by_range) os << ' ' << fixed(d, d < 1 ? 3 : 1);
    os << '\n';
  }
  os << "aerial: " << aerial_points << " points, " << fixed(aerial_density, 1) << " points/m^2; at the ground submaps: "
     << fixed(aerial_submap_points, 0) << " points, " << fixed(aerial_submap_voxels_nonground, 0)
     << " non-ground 0.8 m voxels\n";
  for (const auto& p : pairs)
    os << "ground-ground overlap " << p.a << " vs " << p.b << ": " << fixed(p.overlap, 3) << " (non-ground "
       << fixed(p.overlap_nonground, 3) << ") over " << p.submaps << " revisited submaps\n";
  return os.str();
}

std::string RealismFigures::toJson() const {
  nlohmann::ordered_json j;
  auto number = [](double v) { return std::isnan(v) ? nlohmann::ordered_json() : nlohmann::ordered_json(v); };
  j["runs"] = nlohmann::ordered_json::array();
  for (const auto& r : runs) {
    nlohmann::ordered_json jr;
    jr["name"] = r.name;
    jr["scans"] = r.scans;
    jr["submaps"] = r.submaps;
    jr["points_per_scan"] = number(r.points_per_scan);
    jr["submap_points"] = number(r.submap_points);
    jr["submap_voxels_nonground"] = number(r.submap_voxels_nonground);
    jr["overlap_aerial"] = number(r.overlap_aerial);
    jr["overlap_aerial_nonground"] = number(r.overlap_aerial_nonground);
    jr["density_by_range"] = nlohmann::ordered_json::array();
    for (double d : r.density_by_range) jr["density_by_range"].push_back(number(d));
    j["runs"].push_back(jr);
  }
  j["range_bin_m"] = range_bin;
  j["aerial"] = {{"points", aerial_points}, {"density_per_m2", number(aerial_density)},
                 {"submap_points", number(aerial_submap_points)},
                 {"submap_voxels_nonground", number(aerial_submap_voxels_nonground)}};
  j["ground_pairs"] = nlohmann::ordered_json::array();
  for (const auto& p : pairs)
    j["ground_pairs"].push_back({{"a", p.a}, {"b", p.b}, {"submaps", p.submaps}, {"overlap", number(p.overlap)},
                                 {"overlap_nonground", number(p.overlap_nonground)}});
  return j.dump(2) + "\n";
}

}  // namespace simulation
}  // namespace pcl_hfl
