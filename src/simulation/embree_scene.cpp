// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/embree_scene.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include <embree3/rtcore.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace simulation {

namespace {
// Geometry ids of the top-level scene: the two unique meshes, then one per instance.
constexpr unsigned kTerrainId = 0, kBuildingsId = 1, kFirstInstanceId = 2;
// Prototypes are cut into parts of about this size, each its own BVH and instance: a whole tree's box would be
// crossed by most rays passing under or through the canopy, each crossing costing a descent into the tree's BVH.
constexpr float kPartCell = 4.0f;
constexpr int kGridNodes = 4096;  // nodes per side of one terrain sub-grid (Embree allows up to 32767)

/** Splits a mesh into its connected pieces (primitives), grouped by the cell of their box centre. */
std::vector<TriangleMesh> cutIntoParts(const TriangleMesh& mesh) {
  const auto& tris = mesh.getTriangles();
  std::vector<std::uint32_t> parent(mesh.getVertices().size());
  for (std::uint32_t i = 0; i < parent.size(); ++i) parent[i] = i;
  auto find = [&](std::uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (const auto& t : tris) {
    parent[find(t[1])] = find(t[0]);
    parent[find(t[2])] = find(t[0]);
  }
  std::map<std::uint32_t, Eigen::AlignedBox3f> component_box;
  for (const auto& t : tris)
    for (auto v : t) component_box[find(t[0])].extend(mesh.getVertices()[v]);
  std::map<std::array<int, 3>, std::size_t> cell_part;
  std::map<std::uint32_t, std::size_t> component_part;
  for (const auto& [root, box] : component_box) {
    const Eigen::Vector3f c = box.center() / kPartCell;
    const std::array<int, 3> cell = {static_cast<int>(std::floor(c.x())), static_cast<int>(std::floor(c.y())),
                                     static_cast<int>(std::floor(c.z()))};
    component_part[root] = cell_part.emplace(cell, cell_part.size()).first->second;
  }
  std::vector<TriangleMesh> parts(cell_part.size());
  std::vector<std::map<std::uint32_t, std::uint32_t>> remap(parts.size());
  for (std::size_t k = 0; k < tris.size(); ++k) {
    const std::size_t part = component_part[find(tris[k][0])];
    std::uint32_t idx[3];
    for (int j = 0; j < 3; ++j) {
      auto it = remap[part].find(tris[k][j]);
      if (it == remap[part].end()) it = remap[part].emplace(tris[k][j], parts[part].addVertex(mesh.getVertices()[tris[k][j]])).first;
      idx[j] = it->second;
    }
    parts[part].addTriangle(idx[0], idx[1], idx[2], mesh.getMaterials()[k]);
  }
  return parts;
}

double secondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void checkDevice(RTCDevice device, const char* what) {
  const RTCError e = rtcGetDeviceError(device);
  if (e != RTC_ERROR_NONE) throw Exception(std::string("Embree failed to ") + what + " (error " + std::to_string(e) + ")");
}

RTCGeometry triangleGeometry(RTCDevice device, const TriangleMesh& mesh, RTCBuildQuality quality) {
  RTCGeometry g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
  auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                        3 * sizeof(float), mesh.getVertices().size()));
  auto* t = static_cast<unsigned*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                           3 * sizeof(unsigned), mesh.size()));
  if (!v || !t) {
    rtcReleaseGeometry(g);
    throw Exception("Embree could not allocate a mesh of " + std::to_string(mesh.size()) + " triangles");
  }
  for (const auto& p : mesh.getVertices()) {
    *v++ = p.x();
    *v++ = p.y();
    *v++ = p.z();
  }
  for (const auto& tri : mesh.getTriangles()) {
    *t++ = tri[0];
    *t++ = tri[1];
    *t++ = tri[2];
  }
  rtcSetGeometryBuildQuality(g, quality);
  rtcCommitGeometry(g);
  return g;
}

/** Fills an Embree SoA packet type (RTCRayHit8 or RTCRayHit16) from rays. */
template <int K, typename Packet>
void fillPacket(const Ray* rays, std::size_t count, Packet& p, int* valid) {
  for (int i = 0; i < K; ++i) {
    const bool on = static_cast<std::size_t>(i) < count;
    valid[i] = on ? -1 : 0;
    const Ray& r = rays[on ? i : 0];
    p.ray.org_x[i] = r.origin.x();
    p.ray.org_y[i] = r.origin.y();
    p.ray.org_z[i] = r.origin.z();
    p.ray.dir_x[i] = r.direction.x();
    p.ray.dir_y[i] = r.direction.y();
    p.ray.dir_z[i] = r.direction.z();
    p.ray.tnear[i] = r.tnear;
    p.ray.tfar[i] = r.tfar;
    p.ray.time[i] = 0.0f;
    p.ray.mask[i] = 0xFFFFFFFFu;
    p.ray.id[i] = 0;
    p.ray.flags[i] = 0;
    p.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
    p.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
  }
}
}  // namespace

const char* toString(TraversalMode mode) {
  switch (mode) {
    case TraversalMode::kSingle: return "single";
    case TraversalMode::kPacket8: return "packet8";
    case TraversalMode::kPacket16: return "packet16";
    case TraversalMode::kStream: return "stream";
  }
  return "?";
}

TraversalMode parseTraversalMode(const std::string& name) {
  for (auto m : {TraversalMode::kSingle, TraversalMode::kPacket8, TraversalMode::kPacket16, TraversalMode::kStream})
    if (name == toString(m)) return m;
  throw InvalidInputError("unknown traversal mode '" + name + "' (single | packet8 | packet16 | stream)");
}

struct EmbreeScene::Impl {
  struct Placed {
    std::uint32_t part;
    Eigen::Matrix3f rotation;  ///< object-to-map rotation: Embree reports instance normals in object space
  };
  RTCDevice device = nullptr;
  std::vector<TriangleMesh> parts;
  std::vector<RTCScene> part_scenes;
  std::vector<std::vector<std::uint32_t>> prototype_parts;
  RTCScene top = nullptr;
  Terrain::Patch patch;               ///< the terrain nodes meshed (as Embree grids)
  std::vector<Terrain::Patch> grids;  ///< sub-grids of the patch (i0, j0 relative to it)
  TriangleMesh buildings;
  std::vector<Placed> placed;
  const Terrain* terrain = nullptr;

  ~Impl() {
    if (top) rtcReleaseScene(top);
    for (RTCScene s : part_scenes) rtcReleaseScene(s);
    if (device) rtcReleaseDevice(device);
  }

  /** One hit from Embree's fields; the per-width loops below all end here. */
  void convert(unsigned geom, unsigned inst, unsigned prim, float u, float v, float t, float nx, float ny, float nz,
               RayHit& out) const {
    out.hit = geom != RTC_INVALID_GEOMETRY_ID;
    if (!out.hit) return;
    out.t = t;
    Eigen::Vector3f n(nx, ny, nz);
    if (inst != RTC_INVALID_GEOMETRY_ID) {
      const Placed& p = placed[inst - kFirstInstanceId];
      out.material = parts[p.part].getMaterials()[prim];
      n = p.rotation * n;
    } else if (geom == kTerrainId) {
      // Grid hits report the sub-grid as primID and u, v over it.
      const Terrain::Patch& g = grids[prim];
      const int i = std::clamp(static_cast<int>(u * (g.width - 1)), 0, g.width - 2);
      const int j = std::clamp(static_cast<int>(v * (g.height - 1)), 0, g.height - 2);
      out.material = terrain->getCellMaterial(patch.i0 + g.i0 + i, patch.j0 + g.j0 + j);
    } else {
      out.material = buildings.getMaterials()[prim];
    }
    out.normal = n.normalized();
  }
};

EmbreeScene::EmbreeScene(World::ConstPtr world, int threads) : world_(std::move(world)), impl_(new Impl) {
  if (!world_) throw InvalidInputError("EmbreeScene: no world");
  const std::string config = threads > 0 ? "threads=" + std::to_string(threads) : std::string();
  impl_->device = rtcNewDevice(config.empty() ? nullptr : config.c_str());
  if (!impl_->device) throw Exception("Embree: cannot create a device");
  const auto t0 = std::chrono::steady_clock::now();
  for (const auto& proto : world_->getPrototypes()) {
    impl_->prototype_parts.emplace_back();
    for (auto& part : cutIntoParts(proto.mesh)) {
      RTCScene s = rtcNewScene(impl_->device);
      rtcSetSceneBuildQuality(s, RTC_BUILD_QUALITY_HIGH);
      RTCGeometry g = triangleGeometry(impl_->device, part, RTC_BUILD_QUALITY_HIGH);
      rtcAttachGeometryByID(s, g, 0);
      rtcReleaseGeometry(g);
      rtcCommitScene(s);
      impl_->prototype_parts.back().push_back(static_cast<std::uint32_t>(impl_->parts.size()));
      impl_->parts.push_back(std::move(part));
      impl_->part_scenes.push_back(s);
    }
  }
  checkDevice(impl_->device, "build the prototype BVHs");
  stats_.prototypes = world_->getPrototypes().size();
  stats_.prototype_parts = impl_->parts.size();
  stats_.prototype_build_seconds = secondsSince(t0);
}

EmbreeScene::~EmbreeScene() = default;

void EmbreeScene::build(const WorldState& state, const Eigen::AlignedBox2d& region) {
  const auto t0 = std::chrono::steady_clock::now();
  Impl& im = *impl_;
  if (im.top) rtcReleaseScene(im.top);
  im.top = rtcNewScene(im.device);
  region_ = region;
  stats_.instances = stats_.part_instances = stats_.instanced_triangles = 0;

  const Terrain& terrain = world_->getTerrain();
  im.terrain = &terrain;
  im.patch = terrain.patchFor(region);
  if (!im.patch.empty()) {
    const Terrain::Patch& p = im.patch;
    RTCGeometry g = rtcNewGeometry(im.device, RTC_GEOMETRY_TYPE_GRID);
    auto* v = static_cast<float*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                          3 * sizeof(float), static_cast<std::size_t>(p.width) * p.height));
    // Embree grids hold at most 32767 x 32767 nodes: tile the patch into sub-grids sharing their edge nodes.
    im.grids.clear();
    for (int j = 0; j + 1 < p.height; j += kGridNodes - 1)
      for (int i = 0; i + 1 < p.width; i += kGridNodes - 1)
        im.grids.push_back({i, j, std::min(kGridNodes, p.width - i), std::min(kGridNodes, p.height - j)});
    auto* grid = static_cast<RTCGrid*>(rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_GRID, 0, RTC_FORMAT_GRID,
                                                               sizeof(RTCGrid), im.grids.size()));
    if (!v || !grid) {
      rtcReleaseGeometry(g);
      throw Exception("Embree could not allocate the terrain grid");
    }
    for (int j = 0; j < p.height; ++j)
      for (int i = 0; i < p.width; ++i) {
        *v++ = static_cast<float>((p.i0 + i) * terrain.getSpacing());
        *v++ = static_cast<float>((p.j0 + j) * terrain.getSpacing());
        *v++ = terrain.getNodeHeight(p.i0 + i, p.j0 + j);
      }
    for (const auto& sub : im.grids) {
      grid->startVertexID = static_cast<unsigned>(sub.j0 * p.width + sub.i0);
      grid->stride = static_cast<unsigned>(p.width);
      grid->width = static_cast<unsigned short>(sub.width);
      grid->height = static_cast<unsigned short>(sub.height);
      ++grid;
    }
    rtcCommitGeometry(g);
    rtcAttachGeometryByID(im.top, g, kTerrainId);
    rtcReleaseGeometry(g);
  }
  im.buildings = TriangleMesh();
  for (const auto& m : world_->getStaticMeshes())
    if (region.intersects(Eigen::AlignedBox2d(m.bounds.min().head<2>().cast<double>(),
                                              m.bounds.max().head<2>().cast<double>())))
      im.buildings.append(m.mesh);
  if (!im.buildings.empty()) {
    RTCGeometry g = triangleGeometry(im.device, im.buildings, RTC_BUILD_QUALITY_MEDIUM);
    rtcAttachGeometryByID(im.top, g, kBuildingsId);
    rtcReleaseGeometry(g);
  }
  stats_.unique_triangles = (im.patch.empty() ? 0 : 2 * static_cast<std::size_t>(im.patch.width - 1) * (im.patch.height - 1)) +
                            im.buildings.size();

  im.placed.clear();
  const auto& protos = world_->getPrototypes();
  for (const auto& inst : state.instances) {
    const ObjectPrototype& proto = protos.at(inst.prototype);
    const float reach = proto.radius * inst.scale;
    const Eigen::AlignedBox2d footprint(
        Eigen::Vector2d(inst.position.x() - reach, inst.position.y() - reach),
        Eigen::Vector2d(inst.position.x() + reach, inst.position.y() + reach));
    if (proto.mesh.empty() || !region.intersects(footprint)) continue;
    const Eigen::Affine3f xf = inst.transform();
    float m[12];
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 3; ++r) m[3 * c + r] = xf.matrix()(r, c);
    const Eigen::Matrix3f rotation = Eigen::AngleAxisf(inst.yaw, Eigen::Vector3f::UnitZ()).toRotationMatrix();
    for (std::uint32_t part : im.prototype_parts[inst.prototype]) {
      RTCGeometry g = rtcNewGeometry(im.device, RTC_GEOMETRY_TYPE_INSTANCE);
      rtcSetGeometryInstancedScene(g, im.part_scenes[part]);
      rtcSetGeometryTimeStepCount(g, 1);
      rtcSetGeometryTransform(g, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, m);
      rtcCommitGeometry(g);
      rtcAttachGeometryByID(im.top, g, kFirstInstanceId + static_cast<unsigned>(im.placed.size()));
      rtcReleaseGeometry(g);
      im.placed.push_back({part, rotation});
    }
    ++stats_.instances;
    stats_.instanced_triangles += proto.mesh.size();
  }
  stats_.part_instances = im.placed.size();
  rtcCommitScene(im.top);
  checkDevice(im.device, "build the scene BVH");
  stats_.build_seconds = secondsSince(t0);
}

void EmbreeScene::intersect(const Ray* rays, RayHit* hits, std::size_t n, TraversalMode mode) const {
  const Impl& im = *impl_;
  if (!im.top) throw InvalidInputError("EmbreeScene::intersect before build()");
  RTCIntersectContext ctx;
  rtcInitIntersectContext(&ctx);
  if (mode != TraversalMode::kSingle) ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
  auto toEmbree = [](const Ray& r, RTCRayHit& rh) {
    rh.ray.org_x = r.origin.x();
    rh.ray.org_y = r.origin.y();
    rh.ray.org_z = r.origin.z();
    rh.ray.dir_x = r.direction.x();
    rh.ray.dir_y = r.direction.y();
    rh.ray.dir_z = r.direction.z();
    rh.ray.tnear = r.tnear;
    rh.ray.tfar = r.tfar;
    rh.ray.time = 0.0f;
    rh.ray.mask = 0xFFFFFFFFu;
    rh.ray.id = 0;
    rh.ray.flags = 0;
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  };
  switch (mode) {
    case TraversalMode::kSingle:
      for (std::size_t i = 0; i < n; ++i) {
        RTCRayHit rh;
        toEmbree(rays[i], rh);
        rtcIntersect1(im.top, &ctx, &rh);
        im.convert(rh.hit.geomID, rh.hit.instID[0], rh.hit.primID, rh.hit.u, rh.hit.v, rh.ray.tfar, rh.hit.Ng_x, rh.hit.Ng_y,
                   rh.hit.Ng_z, hits[i]);
      }
      break;
    case TraversalMode::kStream: {
      thread_local std::vector<RTCRayHit> buffer;
      buffer.resize(n);
      for (std::size_t i = 0; i < n; ++i) toEmbree(rays[i], buffer[i]);
      rtcIntersect1M(im.top, &ctx, buffer.data(), static_cast<unsigned>(n), sizeof(RTCRayHit));
      for (std::size_t i = 0; i < n; ++i) {
        const RTCRayHit& rh = buffer[i];
        im.convert(rh.hit.geomID, rh.hit.instID[0], rh.hit.primID, rh.hit.u, rh.hit.v, rh.ray.tfar, rh.hit.Ng_x, rh.hit.Ng_y,
                   rh.hit.Ng_z, hits[i]);
      }
      break;
    }
    case TraversalMode::kPacket8:
    case TraversalMode::kPacket16: {
      auto run = [&](auto& packet, auto width, auto call) {
        constexpr int K = decltype(width)::value;
        alignas(64) int valid[K];
        for (std::size_t b = 0; b < n; b += K) {
          const std::size_t count = std::min<std::size_t>(K, n - b);
          fillPacket<K>(rays + b, count, packet, valid);
          call(valid, im.top, &ctx, &packet);
          for (std::size_t i = 0; i < count; ++i)
            im.convert(packet.hit.geomID[i], packet.hit.instID[0][i], packet.hit.primID[i],
                       packet.hit.u[i], packet.hit.v[i], packet.ray.tfar[i], packet.hit.Ng_x[i], packet.hit.Ng_y[i], packet.hit.Ng_z[i], hits[b + i]);
        }
      };
      if (mode == TraversalMode::kPacket8) {
        alignas(64) RTCRayHit8 packet;
        run(packet, std::integral_constant<int, 8>(), rtcIntersect8);
      } else {
        alignas(64) RTCRayHit16 packet;
        run(packet, std::integral_constant<int, 16>(), rtcIntersect16);
      }
      break;
    }
  }
}

}  // namespace simulation
}  // namespace pcl_hfl
