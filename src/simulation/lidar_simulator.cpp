// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/lidar_simulator.h>

#include <algorithm>
#include <cmath>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/simulation/random.h>
#include <pcl_hfl/threading.h>

namespace pcl_hfl {
namespace simulation {

namespace {
constexpr std::size_t kBlock = 256;  // pulses per work item
constexpr int kMaxCasts = 32;        // ray queries per pulse (a beam grazing many crowns)
constexpr float kStep = 1e-3f;       // restart distance past a crossed surface, metres
constexpr float kMinExtinction = 1e-5f;

struct Pulse {
  Eigen::Vector3f origin, direction;  // map frame (direction jittered inside the divergence cone)
  Eigen::Vector3f nominal;            // sensor frame: where the sensor believes it fired
  Eigen::Isometry3f to_output;        // firing sensor frame -> output frame
  Random rng{0};
  float t = 0.0f, sigma = 0.0f, energy = 1.0f, last_range = 0.0f, time = 0.0f;
  Material medium = Material::kLeaves;
  int returns = 0, casts = 0;
  std::uint16_t channel = 0;
  bool alive = true;
};

struct KeyedPoint {
  std::uint32_t pulse;
  ScanPoint point;
};
}  // namespace

LidarSimulator::LidarSimulator(const EmbreeScene& scene, const ScannerModel& model, std::uint64_t seed)
    : scene_(scene), model_(model), seed_(seed) {
  if (!model_.pattern) throw InvalidInputError("LidarSimulator: scanner '" + model_.name + "' has no pattern");
  if (!(model_.range_max > model_.range_min) || model_.range_min < 0 || model_.max_returns < 1 ||
      model_.max_returns > 8 || model_.dropout < 0 || model_.dropout > 1 || model_.range_noise < 0)
    throw InvalidInputError("LidarSimulator: scanner '" + model_.name + "' has unusable physics parameters");
}

Eigen::Isometry3d LidarSimulator::sensorPose(const Eigen::Isometry3d& platform, double time) const {
  Eigen::Isometry3d mount = Eigen::Isometry3d::Identity();
  mount.linear() = model_.mount_rotation;
  mount.translation() = model_.mount_offset;
  if (model_.mount_spin_hz != 0.0) {
    const double turns = model_.mount_spin_hz * time;
    Eigen::Isometry3d spin = Eigen::Isometry3d::Identity();
    spin.linear() = Eigen::AngleAxisd(2.0 * EIGEN_PI * (turns - std::floor(turns)), Eigen::Vector3d::UnitZ()).toRotationMatrix();
    mount = spin * mount;
  }
  return platform * mount;
}

double LidarSimulator::reach() const { return model_.range_max; }

void LidarSimulator::scan(const Trajectory& platform, std::uint64_t frame, double start, Scan& out) const {
  std::vector<Firing> firings;
  model_.pattern->generate(frame, firings);
  out.frame = frame;
  out.time = start;
  out.pose = sensorPose(platform.poseAt(start), start);
  out.points.clear();
  out.pulses = firings.size();
  out.rays = 0;
  if (firings.empty()) return;
  const Eigen::Isometry3d ref_inverse = out.pose.inverse();
  const auto blocks = static_cast<long>((firings.size() + kBlock - 1) / kBlock);
  std::vector<std::vector<KeyedPoint>> parts(static_cast<std::size_t>(blocks));
  std::vector<std::size_t> rays(static_cast<std::size_t>(blocks), 0);
  const ScannerModel& m = model_;
  const float range_max = static_cast<float>(m.range_max), range_min = static_cast<float>(m.range_min);
  const float sep = static_cast<float>(m.return_separation), noise = static_cast<float>(m.range_noise);
  const float jitter = static_cast<float>(m.divergence / 4.0);  // 2 sigma = the half-angle of the cone
  const int threads = threads_ > 0 ? threads_ : getNumThreads();

#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
  for (long b = 0; b < blocks; ++b) {
    const std::size_t first = static_cast<std::size_t>(b) * kBlock;
    const std::size_t count = std::min(kBlock, firings.size() - first);
    // Poses at the block's first and last firing; in between (under a millisecond) interpolation is exact enough.
    const double ta = firings[first].time, tb = firings[first + count - 1].time;
    const Eigen::Isometry3d pa = sensorPose(platform.poseAt(start + ta), start + ta);
    const Eigen::Isometry3d pb = sensorPose(platform.poseAt(start + tb), start + tb);
    const Eigen::Quaterniond qa(pa.linear()), qb(pb.linear());
    std::vector<Pulse> pulses(count);
    for (std::size_t i = 0; i < count; ++i) {
      const Firing& f = firings[first + i];
      Pulse& p = pulses[i];
      const double a = tb > ta ? (f.time - ta) / (tb - ta) : 0.0;
      Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
      pose.linear() = qa.slerp(a, qb).toRotationMatrix();
      pose.translation() = (1.0 - a) * pa.translation() + a * pb.translation();
      p.rng = Random(seed_, frame, first + i);
      p.alive = !p.rng.chance(m.dropout);
      p.nominal = f.direction;
      p.time = static_cast<float>(f.time);
      p.channel = f.channel;
      const Eigen::Vector3f helper = std::abs(f.direction.z()) < 0.9f ? Eigen::Vector3f::UnitZ() : Eigen::Vector3f::UnitX();
      const Eigen::Vector3f u = helper.cross(f.direction).normalized(), v = f.direction.cross(u);
      const float ju = jitter * static_cast<float>(p.rng.normal()), jv = jitter * static_cast<float>(p.rng.normal());
      p.direction = (pose.linear().cast<float>() * (f.direction + ju * u + jv * v)).normalized();
      p.origin = pose.translation().cast<float>();
      switch (point_frame_) {
        case PointFrame::kRaw: p.to_output.setIdentity(); break;
        case PointFrame::kDeskewed: p.to_output = (ref_inverse * pose).cast<float>(); break;
        case PointFrame::kMap: p.to_output = pose.cast<float>(); break;
      }
    }

    std::vector<KeyedPoint>& part = parts[static_cast<std::size_t>(b)];
    // Records a return at distance d with effective reflectivity rho; false when it is too weak or unresolved.
    auto record = [&](Pulse& p, std::uint32_t index, float d, float rho, Material label) {
      if (p.returns > 0 && d - p.last_range < sep) return false;
      const float range = d + noise * static_cast<float>(p.rng.normal());
      const float floor = range_max * std::sqrt(std::max(rho, 1e-4f) / static_cast<float>(m.reference_reflectivity)) *
                          static_cast<float>(p.rng.uniform(0.9, 1.1));
      if (range < range_min || range > std::min(floor, range_max)) return false;
      KeyedPoint k;
      k.pulse = index;
      k.point.position = p.to_output * (range * p.nominal);
      k.point.intensity = std::min(255.0f, 255.0f * rho);
      k.point.time = p.time;
      k.point.label = label;
      k.point.channel = p.channel;
      k.point.return_index = static_cast<std::uint8_t>(p.returns);
      part.push_back(k);
      ++p.returns;
      p.last_range = d;
      return true;
    };

    std::vector<std::uint32_t> active;
    std::vector<Ray> ray_batch;
    std::vector<RayHit> hit_batch;
    for (std::uint32_t i = 0; i < count; ++i)
      if (pulses[i].alive) active.push_back(i);
    while (!active.empty()) {
      ray_batch.resize(active.size());
      hit_batch.resize(active.size());
      for (std::size_t k = 0; k < active.size(); ++k) {
        const Pulse& p = pulses[active[k]];
        ray_batch[k].origin = p.origin;
        ray_batch[k].direction = p.direction;
        ray_batch[k].tnear = p.casts == 0 ? 0.0f : p.t + kStep;
        ray_batch[k].tfar = range_max;
      }
      scene_.intersect(ray_batch.data(), hit_batch.data(), active.size(), mode_);
      rays[static_cast<std::size_t>(b)] += active.size();
      std::size_t kept = 0;
      for (std::size_t k = 0; k < active.size(); ++k) {
        const std::uint32_t index = active[k];
        Pulse& p = pulses[index];
        const RayHit& h = hit_batch[k];
        ++p.casts;
        const float surface = h.hit ? h.t : range_max;
        // Inside foliage: partial returns at exponential free paths before the next surface.
        while (p.alive && p.sigma > kMinExtinction) {
          const float event = p.t + static_cast<float>(p.rng.exponential(p.sigma));
          if (event >= surface) break;
          const float intercepted = static_cast<float>(p.rng.uniform(0.3, 1.0));
          const float rho = materialProperties(p.medium).reflectivity * p.energy * intercepted;
          const bool recorded = record(p, first + index, event, rho, p.medium);
          p.energy *= 1.0f - 0.8f * intercepted;
          p.t = event;
          if (recorded && (p.returns >= m.max_returns || !p.rng.chance(m.continue_probability))) p.alive = false;
        }
        if (!p.alive || !h.hit) continue;
        const float cos_incidence = std::abs(h.normal.dot(p.direction));
        if (isVolume(h.material)) {
          const float ext = materialProperties(h.material).extinction * foliage_factor_;
          if (h.normal.dot(p.direction) < 0.0f) {
            p.sigma += ext;
            p.medium = h.material;
          } else {
            p.sigma = std::max(0.0f, p.sigma - ext);
          }
          p.t = h.t;
          if (p.casts < kMaxCasts) active[kept++] = index;
          continue;
        }
        record(p, first + index, h.t, materialProperties(h.material).reflectivity * cos_incidence * p.energy,
               h.material);
        p.alive = false;
      }
      active.resize(kept);
    }
    std::stable_sort(part.begin(), part.end(),
                     [](const KeyedPoint& x, const KeyedPoint& y) { return x.pulse < y.pulse; });
  }

  std::size_t total = 0;
  for (const auto& part : parts) total += part.size();
  out.points.reserve(total);
  for (std::size_t b = 0; b < parts.size(); ++b) {
    for (const auto& k : parts[b]) out.points.push_back(k.point);
    out.rays += rays[b];
  }
}

}  // namespace simulation
}  // namespace pcl_hfl
