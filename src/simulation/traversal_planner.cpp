// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/traversal_planner.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace simulation {

namespace {
/** Points of \p path from arc length s0 to s1 (s1 < s0 walks backwards; closed paths wrap), every ~2 m. */
std::vector<Eigen::Vector2d> stretch(const Path& path, double s0, double s1) {
  std::vector<Eigen::Vector2d> out;
  const double len = std::abs(s1 - s0);
  const int n = std::max(1, static_cast<int>(std::ceil(len / 2.0)));
  for (int i = 0; i <= n; ++i) out.push_back(path.pointAt(s0 + (s1 - s0) * i / n));
  return out;
}

void append(std::vector<Eigen::Vector2d>& route, const std::vector<Eigen::Vector2d>& more) {
  for (const auto& p : more)
    if (route.empty() || (p - route.back()).norm() > 1e-6) route.push_back(p);
}

/** Arc length on a closed path of the vertex nearest \p q. */
double arcOf(const Path& path, const Eigen::Vector2d& q) {
  double s = 0.0, best_s = 0.0, best = 1e300;
  for (std::size_t i = 0; i < path.points.size(); ++i) {
    if (i > 0) s += (path.points[i] - path.points[i - 1]).norm();
    const double d = (path.points[i] - q).norm();
    if (d < best) best = d, best_s = s;
  }
  return best_s;
}

/** The first \p max_len metres of a polyline. */
std::vector<Eigen::Vector2d> clip(const std::vector<Eigen::Vector2d>& route, double max_len) {
  std::vector<Eigen::Vector2d> out;
  double acc = 0.0;
  for (const auto& p : route) {
    if (!out.empty()) {
      const double step = (p - out.back()).norm();
      if (acc + step >= max_len) {
        out.push_back(out.back() + (p - out.back()) * ((max_len - acc) / step));
        break;
      }
      acc += step;
    }
    out.push_back(p);
  }
  return out;
}

std::string describe(const std::string& what, double s0, double s1) {
  std::ostringstream os;
  os.precision(0);
  os << std::fixed << what << " " << s0 << "-" << s1 << " m";
  return os.str();
}

std::vector<RunSpec> forestRoutes(const World& world, int runs, double max_len) {
  const auto& paths = world.getPaths();
  const Path& loop = paths.front();
  const double L = loop.length(), len = std::min(max_len, L);
  std::vector<RunSpec> out;
  for (int k = 0; k < runs; ++k) {
    RunSpec r;
    const int pattern = k % 4, round = k / 4;
    const double shift = 0.1 * L * round;
    if (pattern == 0) {  // along the loop
      r.route = stretch(loop, shift, shift + len);
      r.route_description = describe("loop forward", shift, shift + len);
    } else if (pattern == 1) {  // planRuns makes it the previous run backwards
    } else if (pattern == 2 && paths.size() > 1) {
      // Back along a third of run a's stretch to where a cross trail leaves the loop, then across the forest.
      const Path& chord = paths[1 + round % (paths.size() - 1)];
      const double a = arcOf(loop, chord.points.front()), s0 = a + len / 3;
      r.route = stretch(loop, s0, a);
      append(r.route, chord.points);
      r.route_description = describe("loop backward", s0, a) + " then " + chord.name;
    } else {  // the second half of the first stretch, overlapping runs 0 and 1, then beyond
      const double s0 = shift + 0.5 * len;
      r.route = stretch(loop, s0, s0 + len);
      r.route_description = describe("loop forward", s0, s0 + len);
    }
    out.push_back(r);
  }
  return out;
}

std::vector<RunSpec> urbanRoutes(const World& world, int runs, double max_len) {
  std::vector<double> xs, ys;
  for (const auto& p : world.getPaths()) {
    if (p.name.rfind("street_x", 0) == 0) xs.push_back(p.points.front().x());
    if (p.name.rfind("street_y", 0) == 0) ys.push_back(p.points.front().y());
  }
  if (xs.size() < 2 || ys.size() < 2) throw InvalidInputError("planRuns: the town needs at least 2 x 2 streets");
  std::sort(xs.begin(), xs.end());
  std::sort(ys.begin(), ys.end());
  // The largest rectangle of streets round the centre whose perimeter fits max_len.
  std::size_t i0 = (xs.size() - 1) / 2, i1 = i0 + 1, j0 = (ys.size() - 1) / 2, j1 = j0 + 1;
  auto perimeter = [&](std::size_t a, std::size_t b, std::size_t c, std::size_t d) {
    return 2 * (xs[b] - xs[a]) + 2 * (ys[d] - ys[c]);
  };
  for (bool grew = true; grew;) {
    grew = false;
    if (i0 > 0 && perimeter(i0 - 1, i1, j0, j1) <= max_len) --i0, grew = true;
    if (j0 > 0 && perimeter(i0, i1, j0 - 1, j1) <= max_len) --j0, grew = true;
    if (i1 + 1 < xs.size() && perimeter(i0, i1 + 1, j0, j1) <= max_len) ++i1, grew = true;
    if (j1 + 1 < ys.size() && perimeter(i0, i1, j0, j1 + 1) <= max_len) ++j1, grew = true;
  }
  auto rectangle = [&](std::size_t a, std::size_t b, std::size_t c, std::size_t d) {  // counter-clockwise
    return std::vector<Eigen::Vector2d>{{xs[a], ys[c]}, {xs[b], ys[c]}, {xs[b], ys[d]}, {xs[a], ys[d]}, {xs[a], ys[c]}};
  };
  std::vector<RunSpec> out;
  for (int k = 0; k < runs; ++k) {
    RunSpec r;
    const int pattern = k % 4;
    if (pattern == 1) {  // planRuns makes it the previous run backwards
      out.push_back(r);
      continue;
    }
    std::size_t a = i0, b = i1, c = j0, d = j1;
    if (pattern >= 2) {  // shifted by one street (sharing a side with the first loop) where the grid allows
      if (pattern == 2 && b + 1 < xs.size()) ++a, ++b;
      if (pattern == 3 && d + 1 < ys.size()) ++c, ++d;
      if (a == b) --a;
      if (c == d) --c;
    }
    r.route = rectangle(a, b, c, d);
    std::ostringstream os;
    os << "block loop streets x" << a << "-x" << b << " y" << c << "-y" << d << " counter-clockwise";
    r.route_description = os.str();
    out.push_back(r);
  }
  return out;
}
}  // namespace

std::vector<RunSpec> planRuns(const World& world, const TraversalOptions& options) {
  if (options.runs < 0) throw InvalidInputError("planRuns: negative run count");
  if (!(options.max_route_length >= 20.0)) throw InvalidInputError("planRuns: routes must be at least 20 m long");
  if (options.frame_stride < 1) throw InvalidInputError("planRuns: frame stride must be at least 1");
  if (options.runs == 0) return {};
  if (world.getPaths().empty()) throw InvalidInputError("planRuns: the world has no paths");
  const bool forest = world.getOptions().kind == WorldKind::kForest;
  auto sensors = options.sensors;
  if (sensors.empty())
    sensors = forest ? std::vector<std::pair<std::string, Platform>>{{"vlp16_spinning", Platform::kHandheld},
                                                                     {"vlp16_spinning", Platform::kHandheld},
                                                                     {"vlp32c", Platform::kBackpack},
                                                                     {"livox_avia", Platform::kHandheld}}
                     : std::vector<std::pair<std::string, Platform>>{{"vlp32c", Platform::kVehicle},
                                                                     {"vlp32c", Platform::kVehicle},
                                                                     {"vlp16", Platform::kVehicle},
                                                                     {"livox_avia", Platform::kVehicle}};
  auto runs = forest ? forestRoutes(world, options.runs, options.max_route_length)
                     : urbanRoutes(world, options.runs, options.max_route_length);
  for (std::size_t k = 0; k < runs.size(); ++k) {
    RunSpec& r = runs[k];
    // Run b repeats run a backwards (vehicles then keep to the other lane), the closest revisit there is.
    r.route = k % 4 == 1 ? std::vector<Eigen::Vector2d>(runs[k - 1].route.rbegin(), runs[k - 1].route.rend())
                         : clip(r.route, options.max_route_length);
    if (k % 4 == 1) r.route_description = "run " + std::string(1, static_cast<char>('a' + (k - 1) % 26)) + " backwards";
    const auto& s = sensors[k % sensors.size()];
    r.scanner = s.first;
    r.platform = s.second;
    r.day = static_cast<int>(k);
    r.frame_stride = options.frame_stride;
    std::ostringstream name;
    name << "run_" << static_cast<char>('a' + k % 26) << (k >= 26 ? std::to_string(k / 26) : "") << "_" << r.scanner;
    r.name = name.str();
  }
  return runs;
}

}  // namespace simulation
}  // namespace pcl_hfl
