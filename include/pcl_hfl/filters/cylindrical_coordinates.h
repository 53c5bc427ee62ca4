// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file cylindrical_coordinates.h Cartesian <-> HOTFormerLoc cylindrical coordinates as a pcl::FilterIndices. */
#include <pcl/filters/filter_indices.h>
#include <pcl/point_cloud.h>

namespace pcl_hfl {

/** Converts x, y, z of each point to (rho', phi', z) = (2 rho - 1, (phi + pi)/pi - 1, z), clamped to [-1, 1], the
 *  octree frame of the Wild-Places model (spec §2.3); with setInverse(true), back to Cartesian. Other fields are
 *  copied. In the forward direction, with setMaskOutside(true) (the default), points outside the unit cylinder
 *  (|x|,|y|,|z| > 1 or x^2+y^2 > 1) are removed first, as the official pipeline does: filter(Indices&) gives the kept
 *  points, setNegative(true) the removed ones, getRemovedIndices() the complement, as any pcl::FilterIndices. Put
 *  UnitBoxNormalization in front for clouds in metres. */
template <typename PointT>
class CylindricalCoordinates : public pcl::FilterIndices<PointT> {
  using PointCloud = typename pcl::FilterIndices<PointT>::PointCloud;
  using pcl::FilterIndices<PointT>::filter_name_;
  using pcl::FilterIndices<PointT>::input_;
  using pcl::FilterIndices<PointT>::indices_;
  using pcl::FilterIndices<PointT>::removed_indices_;
  using pcl::FilterIndices<PointT>::extract_removed_indices_;
  using pcl::FilterIndices<PointT>::negative_;

 public:
  using Ptr = pcl::shared_ptr<CylindricalCoordinates<PointT>>;
  using ConstPtr = pcl::shared_ptr<const CylindricalCoordinates<PointT>>;

  CylindricalCoordinates() : pcl::FilterIndices<PointT>(true) { filter_name_ = "CylindricalCoordinates"; }

  /** false (default): Cartesian -> cylindrical; true: cylindrical -> Cartesian (no mask). */
  void setInverse(bool inverse) { inverse_ = inverse; }
  bool getInverse() const { return inverse_; }

  /** Forward only: drop points outside the unit cylinder (default true). */
  void setMaskOutside(bool mask) { mask_outside_ = mask; }
  bool getMaskOutside() const { return mask_outside_; }

 protected:
  /** The kept points (or, with setNegative, the removed ones), as indices into the input. */
  void applyFilter(pcl::Indices& indices) override;
  /** The kept points, converted (setNegative: the removed ones, unconverted). */
  void applyFilter(PointCloud& output) override;

 private:
  bool keep(const PointT& p) const;

  bool inverse_ = false;
  bool mask_outside_ = true;
};

}  // namespace pcl_hfl

#ifdef PCL_NO_PRECOMPILE
#include <pcl_hfl/filters/impl/cylindrical_coordinates.hpp>
#endif
