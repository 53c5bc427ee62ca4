// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/world.h>

#include <algorithm>
#include <cmath>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/simulation/random.h>

namespace pcl_hfl {
namespace simulation {

namespace {
constexpr double kTopCell = 10.0;               // surface-top grid, metres
constexpr std::uint32_t kCarIdBase = 1u << 30;  // car ids: base + slot index
// Stream keys of the day-to-day changes.
enum : std::uint64_t { kKeyFall = 101, kKeyFallYaw, kKeyCar, kKeyCarMove };

struct CarDraw {
  bool present = false;
  std::uint32_t model = 0;
  float shift = 0.0f;
};

CarDraw drawCar(std::uint64_t seed, std::size_t slot, int day, std::size_t models) {
  Random rng(seed, kKeyCar, slot, static_cast<std::uint64_t>(day));
  CarDraw d;
  d.present = rng.chance(0.75) && models > 0;
  d.model = models ? rng.below(static_cast<std::uint32_t>(models)) : 0;
  d.shift = static_cast<float>(rng.uniform(-0.8, 0.8));
  return d;
}
}  // namespace

std::string toString(WorldKind kind) { return kind == WorldKind::kForest ? "forest" : "urban"; }

WorldKind parseWorldKind(const std::string& name) {
  if (name == "forest") return WorldKind::kForest;
  if (name == "urban") return WorldKind::kUrban;
  throw InvalidInputError("unknown world kind '" + name + "' (forest | urban)");
}

std::string toString(ObjectKind kind) {
  switch (kind) {
    case ObjectKind::kTree: return "tree";
    case ObjectKind::kShrub: return "shrub";
    case ObjectKind::kLog: return "log";
    case ObjectKind::kStump: return "stump";
    case ObjectKind::kPole: return "pole";
    case ObjectKind::kCar: return "car";
  }
  return "?";
}

std::string toString(ChangeKind kind) {
  switch (kind) {
    case ChangeKind::kFallen: return "fallen";
    case ChangeKind::kRemoved: return "removed";
    case ChangeKind::kCarMoved: return "car_moved";
    case ChangeKind::kCarArrived: return "car_arrived";
    case ChangeKind::kCarLeft: return "car_left";
  }
  return "?";
}

Eigen::Affine3f ObjectInstance::transform() const {
  Eigen::Affine3f t = Eigen::Affine3f::Identity();
  t.translate(position);
  t.rotate(Eigen::AngleAxisf(yaw, Eigen::Vector3f::UnitZ()));
  t.scale(scale);
  return t;
}

double Path::length() const {
  double len = 0.0;
  for (std::size_t i = 0; i + 1 < points.size(); ++i) len += (points[i + 1] - points[i]).norm();
  if (closed && points.size() > 1) len += (points.front() - points.back()).norm();
  return len;
}

Eigen::Vector2d Path::pointAt(double s) const {
  if (points.empty()) throw InvalidInputError("Path::pointAt on an empty path");
  const double total = length();
  if (closed && total > 0) s = s - std::floor(s / total) * total;
  s = std::clamp(s, 0.0, total);
  const std::size_t n = points.size(), segments = closed ? n : n - 1;
  for (std::size_t i = 0; i < segments; ++i) {
    const Eigen::Vector2d a = points[i], b = points[(i + 1) % n];
    const double l = (b - a).norm();
    if (s <= l || i + 1 == segments) return l > 0 ? a + (b - a) * std::min(1.0, s / l) : a;
    s -= l;
  }
  return points.back();
}

World::World(const WorldOptions& params)
    : params_(params), terrain_(params.size_x, params.size_y, params.terrain_spacing) {}

Eigen::AlignedBox2d World::getBounds() const {
  return Eigen::AlignedBox2d(Eigen::Vector2d::Zero(), Eigen::Vector2d(terrain_.getSizeX(), terrain_.getSizeY()));
}

Eigen::AlignedBox3f World::instanceBounds(const ObjectInstance& instance) const {
  const auto& mesh = prototypes_.at(instance.prototype).mesh;
  const Eigen::AlignedBox3f local = mesh.getBounds();
  const Eigen::Affine3f t = instance.transform();
  Eigen::AlignedBox3f box;
  for (int c = 0; c < 8; ++c) box.extend(t * local.corner(static_cast<Eigen::AlignedBox3f::CornerType>(c)));
  return box;
}

WorldState World::getState(int day) const {
  if (day < 0) throw InvalidInputError("World::getState: negative day");
  WorldState state;
  state.day = day;
  const auto& f = params_.foliage_by_day;
  state.foliage_factor = f.empty() ? 1.0f : static_cast<float>(f[static_cast<std::size_t>(day) % f.size()]);
  const double fall_until = params_.fallen_per_day * day;
  const double cut_until = fall_until + params_.removed_per_day * day;
  state.instances.reserve(instances_.size() + parking_slots_.size());
  for (const auto& inst : instances_) {
    const auto& proto = prototypes_[inst.prototype];
    const double u = proto.kind == ObjectKind::kTree ? Random(params_.seed, kKeyFall, inst.id).uniform() : 1.0;
    if (u < fall_until && proto.fallen_prototype >= 0) {
      ObjectInstance fallen = inst;
      fallen.prototype = static_cast<std::uint32_t>(proto.fallen_prototype);
      fallen.yaw = static_cast<float>(Random(params_.seed, kKeyFallYaw, inst.id).uniform(0.0, 6.283185307179586));
      state.instances.push_back(fallen);
      state.changes.push_back({inst.id, ChangeKind::kFallen});
    } else if (u < cut_until && proto.stump_prototype >= 0) {
      ObjectInstance stump = inst;
      stump.prototype = static_cast<std::uint32_t>(proto.stump_prototype);
      state.instances.push_back(stump);
      state.changes.push_back({inst.id, ChangeKind::kRemoved});
    } else {
      state.instances.push_back(inst);
    }
  }
  for (std::size_t k = 0; k < parking_slots_.size(); ++k) {
    const CarDraw base = drawCar(params_.seed, k, 0, car_prototypes_.size());
    const bool redraw = day > 0 && Random(params_.seed, kKeyCarMove, k, static_cast<std::uint64_t>(day)).chance(
                                       params_.cars_moved);
    const CarDraw d = redraw ? drawCar(params_.seed, k, day, car_prototypes_.size()) : base;
    const auto id = kCarIdBase + static_cast<std::uint32_t>(k);
    if (redraw) {
      if (base.present && !d.present) state.changes.push_back({id, ChangeKind::kCarLeft});
      if (!base.present && d.present) state.changes.push_back({id, ChangeKind::kCarArrived});
      if (base.present && d.present) state.changes.push_back({id, ChangeKind::kCarMoved});
    }
    if (!d.present) continue;
    const ParkingSlot& slot = parking_slots_[k];
    ObjectInstance car;
    car.id = id;
    car.prototype = car_prototypes_[d.model];
    car.yaw = slot.yaw;
    car.position = slot.position + d.shift * Eigen::Vector3f(std::cos(slot.yaw), std::sin(slot.yaw), 0.0f);
    car.position.z() = static_cast<float>(terrain_.getHeight(car.position.x(), car.position.y()));
    state.instances.push_back(car);
  }
  return state;
}

void World::updateSurfaceTop() {
  top_nx_ = std::max(1, static_cast<int>(std::ceil(terrain_.getSizeX() / kTopCell)));
  top_ny_ = std::max(1, static_cast<int>(std::ceil(terrain_.getSizeY() / kTopCell)));
  surface_top_.assign(static_cast<std::size_t>(top_nx_) * top_ny_, -1e30f);
  auto raise = [&](double x0, double y0, double x1, double y1, float z) {
    const int i0 = std::clamp(static_cast<int>(x0 / kTopCell), 0, top_nx_ - 1);
    const int i1 = std::clamp(static_cast<int>(x1 / kTopCell), 0, top_nx_ - 1);
    const int j0 = std::clamp(static_cast<int>(y0 / kTopCell), 0, top_ny_ - 1);
    const int j1 = std::clamp(static_cast<int>(y1 / kTopCell), 0, top_ny_ - 1);
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) {
        float& t = surface_top_[static_cast<std::size_t>(j) * top_nx_ + i];
        t = std::max(t, z);
      }
  };
  const double s = terrain_.getSpacing();
  for (int j = 0; j < terrain_.getNodesY(); ++j)
    for (int i = 0; i < terrain_.getNodesX(); ++i) raise(i * s, j * s, i * s, j * s, terrain_.getNodeHeight(i, j));
  for (const auto& inst : instances_) {
    const Eigen::AlignedBox3f b = instanceBounds(inst);
    raise(b.min().x(), b.min().y(), b.max().x(), b.max().y(), b.max().z());
  }
  for (const auto& m : static_meshes_)
    raise(m.bounds.min().x(), m.bounds.min().y(), m.bounds.max().x(), m.bounds.max().y(), m.bounds.max().z());
}

double World::getSurfaceTop(double x, double y) const {
  if (surface_top_.empty()) return terrain_.getHeight(x, y);
  const int i = std::clamp(static_cast<int>(x / kTopCell), 0, top_nx_ - 1);
  const int j = std::clamp(static_cast<int>(y / kTopCell), 0, top_ny_ - 1);
  return surface_top_[static_cast<std::size_t>(j) * top_nx_ + i];
}

}  // namespace simulation
}  // namespace pcl_hfl
