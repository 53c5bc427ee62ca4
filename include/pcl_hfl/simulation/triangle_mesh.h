// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file triangle_mesh.h The geometry every world object is made of: an indexed triangle soup with one material
 *  per triangle, plus the few closed primitives (frusta, ellipsoids, cones, boxes, gables) the world generators
 *  compose trees, cars and buildings from. Closed primitives are wound outward, which the lidar relies on to tell
 *  entering a foliage volume from leaving it. */
#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <pcl_hfl/simulation/material.h>

namespace pcl_hfl {
namespace simulation {

class Random;

class TriangleMesh {
 public:
  using Ptr = std::shared_ptr<TriangleMesh>;
  using ConstPtr = std::shared_ptr<const TriangleMesh>;
  using Triangle = std::array<std::uint32_t, 3>;

  std::uint32_t addVertex(const Eigen::Vector3f& v);
  void addTriangle(std::uint32_t a, std::uint32_t b, std::uint32_t c, Material m);
  /** Appends \p other transformed by \p transform. */
  void append(const TriangleMesh& other, const Eigen::Affine3f& transform = Eigen::Affine3f::Identity());

  const std::vector<Eigen::Vector3f>& getVertices() const { return vertices_; }
  const std::vector<Triangle>& getTriangles() const { return triangles_; }
  const std::vector<Material>& getMaterials() const { return materials_; }
  std::size_t size() const { return triangles_.size(); }
  bool empty() const { return triangles_.empty(); }
  /** Axis-aligned bounds (min, max); both zero for an empty mesh. */
  Eigen::AlignedBox3f getBounds() const;
  /** Volume enclosed by the triangles whose material satisfies \p filter (positive when wound outward). */
  double signedVolume(bool (*filter)(Material) = nullptr) const;

  /** Closed frustum along p0 -> p1 with radii r0, r1 (a tapered cylinder: trunks, branches, poles, logs). */
  void addFrustum(const Eigen::Vector3f& p0, const Eigen::Vector3f& p1, float r0, float r1, int sides, Material m);
  /** Closed ellipsoid; \p roughness (0..1) displaces vertices radially at random (irregular crowns, bushes). */
  void addEllipsoid(const Eigen::Vector3f& centre, const Eigen::Vector3f& radii, int rings, int segments, Material m,
                    Random* rng = nullptr, float roughness = 0.0f);
  /** Closed cone standing on \p base_centre (conifer crowns). */
  void addCone(const Eigen::Vector3f& base_centre, float radius, float height, int sides, Material m);
  /** Closed box: centre, half extents, rotation about z; \p top may differ from \p m (roofs). */
  void addBox(const Eigen::Vector3f& centre, const Eigen::Vector3f& half, float yaw, Material m, Material top);
  /** Closed gable roof (a triangular prism) whose eaves rectangle is centred on \p centre_at_eave; the ridge runs
   *  along the local x axis, \p rise above the eaves. */
  void addGable(const Eigen::Vector3f& centre_at_eave, const Eigen::Vector2f& half, float yaw, float rise, Material m);

 private:
  std::vector<Eigen::Vector3f> vertices_;
  std::vector<Triangle> triangles_;
  std::vector<Material> materials_;
};

}  // namespace simulation
}  // namespace pcl_hfl
