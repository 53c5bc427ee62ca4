// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/truth_writer.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <set>
#include <sstream>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/pcd_writer.h>

namespace pcl_hfl {
namespace simulation {

namespace {
std::string format(const char* fmt, double a) {
  char s[64];
  std::snprintf(s, sizeof(s), fmt, a);
  return s;
}
std::string num(double v) { return format("%.4f", v); }
}  // namespace

void writeLabels(const std::string& path, const std::vector<std::uint8_t>& labels) {
  io::writeFileAtomically(path, std::string(labels.begin(), labels.end()));
}

std::string meshToObj(const TriangleMesh& mesh, const std::string& name) {
  std::string out = "o " + name + "\n";
  char line[128];
  for (const auto& v : mesh.getVertices()) {
    std::snprintf(line, sizeof(line), "v %.4f %.4f %.4f\n", v.x(), v.y(), v.z());
    out += line;
  }
  int current = -1;
  for (std::size_t t = 0; t < mesh.size(); ++t) {
    const int m = static_cast<int>(mesh.getMaterials()[t]);
    if (m != current) {
      out += std::string("usemtl ") + materialProperties(mesh.getMaterials()[t]).name + "\n";
      current = m;
    }
    const auto& tri = mesh.getTriangles()[t];
    std::snprintf(line, sizeof(line), "f %u %u %u\n", tri[0] + 1, tri[1] + 1, tri[2] + 1);
    out += line;
  }
  return out;
}

void writeWorldTruth(const World& world, const std::vector<int>& days, const std::string& truth_dir) {
  std::error_code ec;
  std::filesystem::create_directories(truth_dir + "/meshes", ec);
  if (ec) throw IOError("cannot create '" + truth_dir + "/meshes': " + ec.message());

  // Terrain: one point per heightfield node, labelled with the class of the cell it starts.
  const Terrain& t = world.getTerrain();
  const std::size_t nx = static_cast<std::size_t>(t.getNodesX()), ny = static_cast<std::size_t>(t.getNodesY());
  PointMatrix nodes(static_cast<Eigen::Index>(nx * ny), 3);
  std::vector<std::uint8_t> labels(nx * ny);
  for (std::size_t j = 0; j < ny; ++j)
    for (std::size_t i = 0; i < nx; ++i) {
      nodes.row(static_cast<Eigen::Index>(j * nx + i)) << static_cast<float>(i * t.getSpacing()),
          static_cast<float>(j * t.getSpacing()), t.getNodeHeight(static_cast<int>(i), static_cast<int>(j));
      labels[j * nx + i] = static_cast<std::uint8_t>(
          t.getCellMaterial(static_cast<int>(std::min(i, nx - 2)), static_cast<int>(std::min(j, ny - 2))));
    }
  io::PcdPointFields fields;
  fields.label = &labels;
  fields.width = nx;
  fields.height = ny;
  io::writePointsPCD(truth_dir + "/terrain.pcd", nodes, fields);

  const auto& protos = world.getPrototypes();
  const WorldState day0 = world.getState(0);
  std::ostringstream objects;
  objects << "id,kind,prototype,x,y,z,yaw,scale,height,radius\n";
  for (const auto& inst : day0.instances) {
    const auto& p = protos[inst.prototype];
    objects << inst.id << ',' << toString(p.kind) << ',' << p.name << ',' << num(inst.position.x()) << ','
            << num(inst.position.y()) << ',' << num(inst.position.z()) << ',' << num(inst.yaw) << ','
            << num(inst.scale) << ',' << num(p.height * inst.scale) << ',' << num(p.radius * inst.scale) << '\n';
  }
  io::writeFileAtomically(truth_dir + "/objects.csv", objects.str());

  std::ostringstream changes;
  changes << "day,object,change,foliage_factor\n";
  for (int day : std::set<int>(days.begin(), days.end())) {
    const WorldState s = world.getState(day);
    for (const auto& c : s.changes)
      changes << day << ',' << c.object << ',' << toString(c.kind) << ',' << num(s.foliage_factor) << '\n';
  }
  io::writeFileAtomically(truth_dir + "/changes.csv", changes.str());

  std::ostringstream buildings;
  buildings << "id,xmin,ymin,zmin,xmax,ymax,zmax\n";
  TriangleMesh all_buildings;
  for (const auto& m : world.getStaticMeshes()) {
    buildings << m.id << ',' << num(m.bounds.min().x()) << ',' << num(m.bounds.min().y()) << ','
              << num(m.bounds.min().z()) << ',' << num(m.bounds.max().x()) << ',' << num(m.bounds.max().y()) << ','
              << num(m.bounds.max().z()) << '\n';
    all_buildings.append(m.mesh);
  }
  io::writeFileAtomically(truth_dir + "/buildings.csv", buildings.str());
  if (!all_buildings.empty())
    io::writeFileAtomically(truth_dir + "/meshes/buildings.obj", meshToObj(all_buildings, "buildings"));
  for (const auto& p : protos) io::writeFileAtomically(truth_dir + "/meshes/" + p.name + ".obj", meshToObj(p.mesh, p.name));

  std::ostringstream paths;
  paths << "path,index,x,y,closed\n";
  for (const auto& p : world.getPaths())
    for (std::size_t i = 0; i < p.points.size(); ++i)
      paths << p.name << ',' << i << ',' << num(p.points[i].x()) << ',' << num(p.points[i].y()) << ','
            << (p.closed ? 1 : 0) << '\n';
  io::writeFileAtomically(truth_dir + "/paths.csv", paths.str());

  std::ostringstream regions;
  regions << "region,xmin,ymin,xmax,ymax\n";
  for (std::size_t r = 0; r < world.getTestRegions().size(); ++r) {
    const auto& b = world.getTestRegions()[r];
    regions << r << ',' << num(b.min().x()) << ',' << num(b.min().y()) << ',' << num(b.max().x()) << ','
            << num(b.max().y()) << '\n';
  }
  io::writeFileAtomically(truth_dir + "/test_regions.csv", regions.str());
}

}  // namespace simulation
}  // namespace pcl_hfl
