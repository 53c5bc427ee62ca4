// SPDX-License-Identifier: BSD-3-Clause
#pragma once
#include <pcl/console/print.h>

#include <pcl_hfl/features/model_estimator.h>

namespace pcl_hfl {

template <typename PointT>
bool ModelEstimator::checkInput(const pcl::PointCloud<PointT>& input, const pcl::Indices& indices,
                                const std::string& name) {
  if (!ensureModel(name)) return false;
  if (input.empty() || indices.empty()) {
    PCL_ERROR("[pcl_hfl::%s::initCompute] The input cloud (or its indices) is empty.\n", name.c_str());
    return false;
  }
  for (const auto i : indices)
    if (i < 0 || static_cast<std::size_t>(i) >= input.size()) {
      PCL_ERROR("[pcl_hfl::%s::initCompute] Index %d is outside the input cloud of %zu points.\n", name.c_str(),
                static_cast<int>(i), input.size());
      return false;
    }
  return true;
}

}  // namespace pcl_hfl
