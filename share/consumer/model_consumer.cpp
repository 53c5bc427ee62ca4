// SPDX-License-Identifier: BSD-3-Clause
// The inference library from an installed package: the PCL estimator and the place-recognition facade, errors caught
// through the library's exception base after including only the facade's header.
#include <cstdio>

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <pcl_hfl/features/global_descriptor_estimation.h>
#include <pcl_hfl/place_recognizer.h>

int main() {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  for (int i = 0; i < 2000; ++i) cloud->push_back(pcl::PointXYZ(0.01f * (i % 50), 0.02f * (i / 50), 0.1f * (i % 7)));

  pcl_hfl::PlaceRecognizer::Options config;
  config.model.preset = "cs-wild-places";
  config.model.random_weights = true;  // no trained weights ship yet
  pcl_hfl::PlaceRecognizer recognizer(config);
  recognizer.addScan(*cloud);
  const auto matches = recognizer.query(*cloud, 1);

  pcl_hfl::GlobalDescriptorEstimation<pcl::PointXYZ> estimator;
  estimator.setModel(std::make_shared<pcl_hfl::HotFormerLoc>(pcl_hfl::ModelConfig::preset("cs-wild-places")));
  estimator.setInputCloud(cloud);
  pcl::PointCloud<pcl_hfl::GlobalDescriptorSignature256> descriptor;
  estimator.compute(descriptor);

  bool refused = false;
  try {
    recognizer.queryDescriptor(std::vector<float>(3, 0.0f));
  } catch (const pcl_hfl::Exception& e) {
    refused = true;
  }
  std::printf("model consumer: %zu match(es), self distance %.2e, estimator gave %zu descriptor(s)\n", matches.size(),
              matches.empty() ? -1.0 : matches[0].distance, descriptor.size());
  return matches.size() == 1 && matches[0].distance < 1e-4f && descriptor.size() == 1 && refused ? 0 : 1;
}
