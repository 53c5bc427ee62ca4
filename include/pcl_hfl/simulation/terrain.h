// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file terrain.h The ground of a simulated world: a regular heightfield with a surface class per cell (soil,
 *  trail, road, sidewalk). The ray tracer meshes only the patch a scanner can reach, so worlds of several kilometres
 *  never exist as one mesh. Each cell is two triangles split along its (i+1, j)-(i, j+1) diagonal, as Embree's grid
 *  geometry splits them, and heights are queried on exactly those triangles. */
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <pcl_hfl/simulation/material.h>

namespace pcl_hfl {
namespace simulation {

class Terrain {
 public:
  using Ptr = std::shared_ptr<Terrain>;
  using ConstPtr = std::shared_ptr<const Terrain>;

  Terrain() = default;
  /** Flat soil covering [0, size_x] x [0, size_y] (the map frame's corner origin) with nodes every \p spacing.
   *  \throws InvalidInputError for non-positive sizes or spacing. */
  Terrain(double size_x, double size_y, double spacing);

  int getNodesX() const { return nx_; }
  int getNodesY() const { return ny_; }
  double getSpacing() const { return spacing_; }
  double getSizeX() const { return (nx_ - 1) * spacing_; }
  double getSizeY() const { return (ny_ - 1) * spacing_; }

  float getNodeHeight(int i, int j) const { return heights_[static_cast<std::size_t>(j) * nx_ + i]; }
  void setNodeHeight(int i, int j, float h) { heights_[static_cast<std::size_t>(j) * nx_ + i] = h; }
  /** Cells are (nx-1) x (ny-1); cell (i, j) spans nodes i..i+1, j..j+1. */
  Material getCellMaterial(int i, int j) const { return cells_[static_cast<std::size_t>(j) * (nx_ - 1) + i]; }
  void setCellMaterial(int i, int j, Material m) { cells_[static_cast<std::size_t>(j) * (nx_ - 1) + i] = m; }

  /** Height of the meshed surface at (x, y), clamped to the grid. */
  double getHeight(double x, double y) const;
  /** Surface class under (x, y), clamped to the grid. */
  Material getSurface(double x, double y) const;
  /** Upward unit normal of the meshed surface at (x, y). */
  Eigen::Vector3d getNormal(double x, double y) const;
  /** Height range over all nodes. */
  Eigen::Vector2f getHeightRange() const;

  /** Paints cells whose centre lies within \p half_width of the polyline with \p m. */
  void paintPolyline(const std::vector<Eigen::Vector2d>& points, double half_width, Material m);

  /** A rectangle of nodes: first node (i0, j0) and the node counts along x and y. */
  struct Patch {
    int i0 = 0, j0 = 0, width = 0, height = 0;
    bool empty() const { return width < 2 || height < 2; }
  };
  /** The nodes of the cells overlapping \p region (empty if it misses the terrain). */
  Patch patchFor(const Eigen::AlignedBox2d& region) const;

 private:
  void cellOf(double x, double y, int& i, int& j, double& u, double& v) const;

  int nx_ = 0, ny_ = 0;
  double spacing_ = 1.0;
  std::vector<float> heights_;
  std::vector<Material> cells_;
};

}  // namespace simulation
}  // namespace pcl_hfl
