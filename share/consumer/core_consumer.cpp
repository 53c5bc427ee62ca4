// SPDX-License-Identifier: BSD-3-Clause
// The core library from an installed package: octree, a PCL filter, a descriptor index, and PCL's kd-trees over
// the signature type (what pcl::registration and pcl::Feature search with). Checks the shipped data is found.
#include <cstdio>
#include <filesystem>

#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>
#ifdef PCL_NO_PRECOMPILE
#include <pcl/kdtree/impl/kdtree_flann.hpp>
#include <pcl/search/impl/kdtree.hpp>
#endif

#include <pcl_hfl/filters/cylindrical_coordinates.h>
#include <pcl_hfl/filters/preprocessing.h>
#include <pcl_hfl/io/descriptor_cloud.h>
#include <pcl_hfl/octree/octree.h>
#include <pcl_hfl/point_types.h>
#include <pcl_hfl/retrieval/descriptor_index.h>

int main() {
  pcl_hfl::PointMatrix points(1000, 3);
  for (int i = 0; i < 1000; ++i) points.row(i) << 0.01f * (i % 10), 0.01f * ((i / 10) % 10), 0.01f * (i / 100);
  pcl_hfl::Octree octree(5);
  octree.build({pcl_hfl::preparePoints(points, pcl_hfl::PreprocessingOptions())});

  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->push_back(pcl::PointXYZ(0.1f, 0.2f, 0.3f));
  pcl_hfl::CylindricalCoordinates<pcl::PointXYZ> cyl;
  cyl.setInputCloud(cloud);
  pcl::PointCloud<pcl::PointXYZ> out;
  cyl.filter(out);

  pcl_hfl::io::DescriptorSet set;
  set.descriptor_size = 256;
  std::vector<float> d(256, 0.0f);
  for (int i = 0; i < 3; ++i) {
    d.assign(256, 0.0f);
    d[i] = 1.0f;
    set.append("place" + std::to_string(i), d.data());
  }
  pcl_hfl::retrieval::DescriptorIndex index;
  index.add(set);
  const auto best = index.search(set.row(2), 1);

  const auto signatures = pcl_hfl::io::toPointCloud(set).makeShared();
  pcl::KdTreeFLANN<pcl_hfl::GlobalDescriptorSignature256> kdtree;
  kdtree.setInputCloud(signatures);
  pcl::search::KdTree<pcl_hfl::GlobalDescriptorSignature256> search;
  search.setInputCloud(signatures);
  pcl::Indices k_indices(1);
  std::vector<float> k_distances(1);
  kdtree.nearestKSearch((*signatures)[1], 1, k_indices, k_distances);
  const int kd_best = k_indices[0];
  search.nearestKSearch((*signatures)[0], 1, k_indices, k_distances);

  bool refused = false;
  try {
    pcl_hfl::Octree bad(1);  // depth out of range
  } catch (const pcl_hfl::Exception&) {
    refused = true;
  }
  const bool data_ok = std::filesystem::is_directory(PCL_HFL_INSTALLED_DATA_DIR "/models");
  std::printf("core consumer: %zu leaves at depth 5, rho'=%.4f, index best %zu, kd-trees %d/%d, data dir %s\n",
              octree.getLevel(5).size(), out[0].x, best.at(0).id, kd_best, k_indices[0], data_ok ? "found" : "MISSING");
  return octree.getLevel(5).size() == 1000 && out.size() == 1 && best.at(0).id == 2 && kd_best == 1 &&
                 k_indices[0] == 0 && refused && data_ok
             ? 0
             : 1;
}
