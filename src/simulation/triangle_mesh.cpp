// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/triangle_mesh.h>

#include <cmath>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/simulation/random.h>

namespace pcl_hfl {
namespace simulation {

namespace {
constexpr float kTwoPi = 6.28318530717958647692f;

/** Two unit vectors completing \p axis to a right-handed orthonormal frame. */
void orthonormalFrame(const Eigen::Vector3f& axis, Eigen::Vector3f& u, Eigen::Vector3f& v) {
  const Eigen::Vector3f helper = std::abs(axis.z()) < 0.9f ? Eigen::Vector3f::UnitZ() : Eigen::Vector3f::UnitX();
  u = helper.cross(axis).normalized();
  v = axis.cross(u);
}
}  // namespace

std::uint32_t TriangleMesh::addVertex(const Eigen::Vector3f& v) {
  vertices_.push_back(v);
  return static_cast<std::uint32_t>(vertices_.size() - 1);
}

void TriangleMesh::addTriangle(std::uint32_t a, std::uint32_t b, std::uint32_t c, Material m) {
  if (a >= vertices_.size() || b >= vertices_.size() || c >= vertices_.size())
    throw InvalidInputError("TriangleMesh::addTriangle: vertex index out of range");
  triangles_.push_back({a, b, c});
  materials_.push_back(m);
}

void TriangleMesh::append(const TriangleMesh& other, const Eigen::Affine3f& transform) {
  const auto base = static_cast<std::uint32_t>(vertices_.size());
  vertices_.reserve(vertices_.size() + other.vertices_.size());
  for (const auto& v : other.vertices_) vertices_.push_back(transform * v);
  triangles_.reserve(triangles_.size() + other.triangles_.size());
  for (const auto& t : other.triangles_) triangles_.push_back({t[0] + base, t[1] + base, t[2] + base});
  materials_.insert(materials_.end(), other.materials_.begin(), other.materials_.end());
}

Eigen::AlignedBox3f TriangleMesh::getBounds() const {
  Eigen::AlignedBox3f box;
  for (const auto& v : vertices_) box.extend(v);
  if (vertices_.empty()) box = Eigen::AlignedBox3f(Eigen::Vector3f::Zero(), Eigen::Vector3f::Zero());
  return box;
}

double TriangleMesh::signedVolume(bool (*filter)(Material)) const {
  double volume = 0.0;
  for (std::size_t i = 0; i < triangles_.size(); ++i) {
    if (filter && !filter(materials_[i])) continue;
    const Eigen::Vector3d a = vertices_[triangles_[i][0]].cast<double>();
    const Eigen::Vector3d b = vertices_[triangles_[i][1]].cast<double>();
    const Eigen::Vector3d c = vertices_[triangles_[i][2]].cast<double>();
    volume += a.dot(b.cross(c)) / 6.0;
  }
  return volume;
}

void TriangleMesh::addFrustum(const Eigen::Vector3f& p0, const Eigen::Vector3f& p1, float r0, float r1, int sides,
                              Material m) {
  const Eigen::Vector3f axis = (p1 - p0).normalized();
  Eigen::Vector3f u, v;
  orthonormalFrame(axis, u, v);
  const auto base = static_cast<std::uint32_t>(vertices_.size());
  for (int s = 0; s < sides; ++s) {
    const float a = kTwoPi * static_cast<float>(s) / static_cast<float>(sides);
    const Eigen::Vector3f dir = std::cos(a) * u + std::sin(a) * v;
    addVertex(p0 + r0 * dir);
    addVertex(p1 + r1 * dir);
  }
  const std::uint32_t c0 = addVertex(p0), c1 = addVertex(p1);
  for (int s = 0; s < sides; ++s) {
    const std::uint32_t a0 = base + 2 * s, a1 = a0 + 1;
    const std::uint32_t b0 = base + 2 * ((s + 1) % sides), b1 = b0 + 1;
    addTriangle(a0, b0, b1, m);  // (u, v, axis) is right-handed, so increasing angle winds outward
    addTriangle(a0, b1, a1, m);
    addTriangle(c0, b0, a0, m);  // bottom cap faces -axis
    addTriangle(c1, a1, b1, m);  // top cap faces +axis
  }
}

void TriangleMesh::addEllipsoid(const Eigen::Vector3f& centre, const Eigen::Vector3f& radii, int rings, int segments,
                                Material m, Random* rng, float roughness) {
  const auto base = static_cast<std::uint32_t>(vertices_.size());
  const std::uint32_t bottom = addVertex(centre - Eigen::Vector3f(0, 0, radii.z()));
  for (int r = 1; r < rings; ++r) {
    const float polar = 3.14159265f * static_cast<float>(r) / static_cast<float>(rings);  // from the bottom
    for (int s = 0; s < segments; ++s) {
      const float a = kTwoPi * static_cast<float>(s) / static_cast<float>(segments);
      const float k = rng ? 1.0f + roughness * static_cast<float>(rng->uniform(-1.0, 1.0)) : 1.0f;
      addVertex(centre + k * Eigen::Vector3f(radii.x() * std::sin(polar) * std::cos(a),
                                             radii.y() * std::sin(polar) * std::sin(a),
                                             -radii.z() * std::cos(polar)));
    }
  }
  const std::uint32_t top = addVertex(centre + Eigen::Vector3f(0, 0, radii.z()));
  auto at = [&](int ring, int s) { return base + 1 + static_cast<std::uint32_t>((ring - 1) * segments + (s % segments)); };
  for (int s = 0; s < segments; ++s) {
    addTriangle(bottom, at(1, s + 1), at(1, s), m);
    for (int r = 1; r + 1 < rings; ++r) {
      addTriangle(at(r, s), at(r, s + 1), at(r + 1, s + 1), m);
      addTriangle(at(r, s), at(r + 1, s + 1), at(r + 1, s), m);
    }
    addTriangle(top, at(rings - 1, s), at(rings - 1, s + 1), m);
  }
}

void TriangleMesh::addCone(const Eigen::Vector3f& base_centre, float radius, float height, int sides, Material m) {
  const std::uint32_t centre = addVertex(base_centre);
  const std::uint32_t apex = addVertex(base_centre + Eigen::Vector3f(0, 0, height));
  const auto ring = static_cast<std::uint32_t>(vertices_.size());
  for (int s = 0; s < sides; ++s) {
    const float a = kTwoPi * static_cast<float>(s) / static_cast<float>(sides);
    addVertex(base_centre + Eigen::Vector3f(radius * std::cos(a), radius * std::sin(a), 0));
  }
  for (int s = 0; s < sides; ++s) {
    const std::uint32_t a = ring + s, b = ring + (s + 1) % sides;
    addTriangle(a, b, apex, m);
    addTriangle(centre, b, a, m);
  }
}

void TriangleMesh::addBox(const Eigen::Vector3f& centre, const Eigen::Vector3f& half, float yaw, Material m,
                          Material top) {
  const Eigen::Matrix3f R = Eigen::AngleAxisf(yaw, Eigen::Vector3f::UnitZ()).toRotationMatrix();
  const auto base = static_cast<std::uint32_t>(vertices_.size());
  for (int i = 0; i < 8; ++i)
    addVertex(centre + R * Eigen::Vector3f((i & 1) ? half.x() : -half.x(), (i & 2) ? half.y() : -half.y(),
                                           (i & 4) ? half.z() : -half.z()));
  // Faces as corner quads (a, b, c, d) counter-clockwise seen from outside.
  const int faces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4}, {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (int f = 0; f < 6; ++f) {
    const Material mf = f == 1 ? top : m;
    addTriangle(base + faces[f][0], base + faces[f][1], base + faces[f][2], mf);
    addTriangle(base + faces[f][0], base + faces[f][2], base + faces[f][3], mf);
  }
}

void TriangleMesh::addGable(const Eigen::Vector3f& centre_at_eave, const Eigen::Vector2f& half, float yaw, float rise,
                            Material m) {
  const Eigen::Matrix3f R = Eigen::AngleAxisf(yaw, Eigen::Vector3f::UnitZ()).toRotationMatrix();
  auto v = [&](float x, float y, float z) { return addVertex(centre_at_eave + R * Eigen::Vector3f(x, y, z)); };
  const std::uint32_t a = v(-half.x(), -half.y(), 0), b = v(half.x(), -half.y(), 0);
  const std::uint32_t c = v(half.x(), half.y(), 0), d = v(-half.x(), half.y(), 0);
  const std::uint32_t e = v(-half.x(), 0, rise), f = v(half.x(), 0, rise);
  addTriangle(a, d, c, m);  // underside faces down
  addTriangle(a, c, b, m);
  addTriangle(a, b, f, m);  // -y slope
  addTriangle(a, f, e, m);
  addTriangle(d, e, f, m);  // +y slope
  addTriangle(d, f, c, m);
  addTriangle(a, e, d, m);  // -x gable end
  addTriangle(b, c, f, m);  // +x gable end
}

}  // namespace simulation
}  // namespace pcl_hfl
