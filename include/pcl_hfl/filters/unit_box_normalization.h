// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file unit_box_normalization.h The official point normalization (spec §2.2) as a pcl::Filter: what a PCL
 *  pipeline puts in front of CylindricalCoordinates or an octree built for a model that normalizes. */
#include <pcl/filters/filter.h>
#include <pcl/point_cloud.h>

#include <pcl_hfl/filters/preprocessing.h>

namespace pcl_hfl {

/** Maps the selected points into [-1, 1]^3 by their bounding box: p' = (p - centre) * 2 / (longest extent +
 *  1e-6), float32 exactly as the official evaluation computes it, then (setMaskOutside, default true) drops the
 *  points that rounding leaves just outside the unit box, as the official |p| <= 1 mask does: the output equals
 *  preparePoints' for a Cartesian model. Other fields are copied; non-finite points are removed (they would poison
 *  the bounding box). getTransform() gives the similarity of the last filter() call, e.g. to map octant centres
 *  back to metres. */
template <typename PointT>
class UnitBoxNormalization : public pcl::Filter<PointT> {
  using PointCloud = typename pcl::Filter<PointT>::PointCloud;
  using pcl::Filter<PointT>::filter_name_;
  using pcl::Filter<PointT>::input_;
  using pcl::Filter<PointT>::indices_;
  using pcl::Filter<PointT>::removed_indices_;
  using pcl::Filter<PointT>::extract_removed_indices_;

 public:
  using Ptr = pcl::shared_ptr<UnitBoxNormalization<PointT>>;
  using ConstPtr = pcl::shared_ptr<const UnitBoxNormalization<PointT>>;

  UnitBoxNormalization() : pcl::Filter<PointT>(true) { filter_name_ = "UnitBoxNormalization"; }

  /** The transform of the last filter() call (identity before). */
  const NormalizationTransform& getTransform() const { return transform_; }

  /** Drop points outside [-1, 1]^3 after normalizing (the official mask; default true). */
  void setMaskOutside(bool mask) { mask_outside_ = mask; }
  bool getMaskOutside() const { return mask_outside_; }

 protected:
  void applyFilter(PointCloud& output) override;

 private:
  NormalizationTransform transform_;
  bool mask_outside_ = true;
};

}  // namespace pcl_hfl

#ifdef PCL_NO_PRECOMPILE
#include <pcl_hfl/filters/impl/unit_box_normalization.hpp>
#endif
