// SPDX-License-Identifier: BSD-3-Clause
// describe_pcd: the HOTFormerLoc global descriptor of one .pcd file, the way any PCL feature is computed.
//
//   describe_pcd IN.pcd
//
// Prints the descriptor's first 8 values and its L2 norm (1 for HOTFormerLoc: the descriptors are L2-normalized).
// Build it against pcl_hfl::pcl_hfl plus PCL's io component (pcl_io), which the library itself does not link.
#include <cmath>
#include <cstdio>

#include <pcl/io/pcd_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <pcl_hfl/features/global_descriptor_estimation.h>

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s IN.pcd\n", argv[0]);
    return 2;
  }

  // 1. Load the cloud with PCL's reader (any PCD layout PCL reads; only x, y, z are used).
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  if (pcl::io::loadPCDFile<pcl::PointXYZ>(argv[1], *cloud) < 0) {
    std::fprintf(stderr, "%s: cannot read %s\n", argv[0], argv[1]);
    return 1;
  }

  // 2. Estimate the descriptor. Without setModel() the estimator uses the shipped default model (models/default.cfg);
  //    call est.setModel(model) to use another one, e.g. the official CS-Wild-Places weights.
  pcl_hfl::GlobalDescriptorEstimation<pcl::PointXYZ> est;
  est.setInputCloud(cloud);
  pcl::PointCloud<pcl_hfl::GlobalDescriptorSignature256> descriptor;
  est.compute(descriptor);

  // 3. As PCL's estimators do, a failure (empty cloud, no model installed) was reported with PCL_ERROR and left the
  //    output empty; on success the output holds exactly one point.
  if (descriptor.size() != 1) {
    std::fprintf(stderr, "%s: no descriptor for %s (%zu points)\n", argv[0], argv[1], cloud->size());
    return 1;
  }

  // 4. Print the first values and the norm.
  const float* values = descriptor[0].descriptor;
  double norm = 0.0;
  for (int i = 0; i < pcl_hfl::GlobalDescriptorSignature256::descriptorSize(); ++i)
    norm += double(values[i]) * values[i];
  std::printf("%s: %zu points, descriptor of %d values\nfirst 8:", argv[1], cloud->size(),
              pcl_hfl::GlobalDescriptorSignature256::descriptorSize());
  for (int i = 0; i < 8; ++i) std::printf(" %.6f", values[i]);
  std::printf("\nnorm: %.6f\n", std::sqrt(norm));
  return 0;
}
