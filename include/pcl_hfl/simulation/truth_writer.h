// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file truth_writer.h Writes a world's ground truth apart from the sensor data, in truth/: the terrain heightfield
 *  (an organised PCD, x y z label), the objects of day 0, the changes of each scanned day, the buildings, the paths,
 *  and every mesh as Wavefront OBJ, so evaluations (ground filters, change detection, registration) can compare the
 *  clouds against the geometry that made them. */
#include <cstdint>
#include <string>
#include <vector>

#include <pcl_hfl/simulation/world.h>

namespace pcl_hfl {
namespace simulation {

/** Writes terrain.pcd, objects.csv, changes.csv (for \p days), buildings.csv, paths.csv, test_regions.csv and
 *  meshes/<prototype>.obj + meshes/buildings.obj under \p truth_dir. \throws IOError. */
void writeWorldTruth(const World& world, const std::vector<int>& days, const std::string& truth_dir);

/** Writes a label file: one byte per point of the cloud beside it, its material code (truth/scan_labels/,
 *  truth/aerial_labels/). \throws IOError. */
void writeLabels(const std::string& path, const std::vector<std::uint8_t>& labels);

/** One mesh as OBJ text (a `usemtl <material>` line wherever the material changes). */
std::string meshToObj(const TriangleMesh& mesh, const std::string& name);

}  // namespace simulation
}  // namespace pcl_hfl
