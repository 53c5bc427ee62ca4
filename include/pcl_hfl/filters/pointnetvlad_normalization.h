// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file pointnetvlad_normalization.h The PointNetVLAD normalization that the CS-Wild-Places ground submaps went
 *  through before they were saved (spec §7 step 6) as a pcl::Filter, so that pcl_hfl can make submaps like them: the
 *  thin PCL adapter of normalizePointNetVlad (pointnetvlad_normalization_core.h), which holds the algorithm. */
#include <Eigen/Core>
#include <pcl/filters/filter.h>
#include <pcl/point_cloud.h>

#include <pcl_hfl/filters/pointnetvlad_normalization_core.h>

namespace pcl_hfl {

/** p' = s (p − c) with c the mean of the points and s = 0.5 / (mean distance of the points to c); then only the
 *  points with every |p'| <= 1 are kept (normalizePointNetVlad() gives the precision). Other fields are copied.
 *  Points with a non-finite coordinate are skipped. The removed points are in getRemovedIndices() when constructed
 *  with extract_removed_indices = true.
 *
 *  Bad input (no finite point, or all points identical): PCL_ERROR and an empty output, as PCL's filters do;
 *  normalizePointNetVlad() throws instead. */
template <typename PointT>
class PointNetVladNormalization : public pcl::Filter<PointT> {
  using PointCloud = typename pcl::Filter<PointT>::PointCloud;
  using pcl::Filter<PointT>::filter_name_;
  using pcl::Filter<PointT>::input_;
  using pcl::Filter<PointT>::indices_;
  using pcl::Filter<PointT>::removed_indices_;
  using pcl::Filter<PointT>::extract_removed_indices_;

 public:
  using Ptr = pcl::shared_ptr<PointNetVladNormalization<PointT>>;
  using ConstPtr = pcl::shared_ptr<const PointNetVladNormalization<PointT>>;

  explicit PointNetVladNormalization(bool extract_removed_indices = false)
      : pcl::Filter<PointT>(extract_removed_indices) {
    filter_name_ = "PointNetVladNormalization";
  }

  /** The centroid c and the scale s of the last run: p = p' / s + c takes a kept point back. */
  const Eigen::Vector3d& getCentroid() const { return centroid_; }
  double getScale() const { return scale_; }

 protected:
  void applyFilter(PointCloud& output) override;

 private:
  Eigen::Vector3d centroid_ = Eigen::Vector3d::Zero();
  double scale_ = 1.0;
};

}  // namespace pcl_hfl

#ifdef PCL_NO_PRECOMPILE
#include <pcl_hfl/filters/impl/pointnetvlad_normalization.hpp>
#endif
