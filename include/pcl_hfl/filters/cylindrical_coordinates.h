#pragma once
/** \file cylindrical_coordinates.h Cartesian <-> HOTFormerLoc cylindrical coordinates as a pcl::Filter. */
#include <pcl/filters/filter.h>
#include <pcl/point_cloud.h>

namespace pcl_hfl {

/** Converts x, y, z of each point to (rho', phi', z) = (2 rho - 1, (phi + pi)/pi - 1, z), clamped to [-1, 1], the
 *  octree frame of the Wild-Places model (spec §2.3); with setInverse(true), back to Cartesian. Other fields are
 *  copied. Points outside the unit cylinder are removed in the forward direction when setMaskOutside(true) (the
 *  default), as the official pipeline does before converting; this uses pcl::Filter's removed-indices mechanism.
 */
template <typename PointT>
class CylindricalCoordinates : public pcl::Filter<PointT> {
  using PointCloud = typename pcl::Filter<PointT>::PointCloud;
  using pcl::Filter<PointT>::filter_name_;
  using pcl::Filter<PointT>::input_;
  using pcl::Filter<PointT>::indices_;
  using pcl::Filter<PointT>::removed_indices_;
  using pcl::Filter<PointT>::extract_removed_indices_;

 public:
  using Ptr = pcl::shared_ptr<CylindricalCoordinates<PointT>>;
  using ConstPtr = pcl::shared_ptr<const CylindricalCoordinates<PointT>>;

  CylindricalCoordinates() : pcl::Filter<PointT>(true) { filter_name_ = "CylindricalCoordinates"; }

  /** false (default): Cartesian -> cylindrical; true: cylindrical -> Cartesian. */
  void setInverse(bool inverse) { inverse_ = inverse; }
  bool getInverse() const { return inverse_; }

  /** Forward only: drop points with |x|,|y|,|z| > 1 or x^2+y^2 > 1 (default true). */
  void setMaskOutside(bool mask) { mask_outside_ = mask; }
  bool getMaskOutside() const { return mask_outside_; }

 protected:
  void applyFilter(PointCloud& output) override;

 private:
  bool inverse_ = false;
  bool mask_outside_ = true;
};

}  // namespace pcl_hfl

#ifdef PCL_NO_PRECOMPILE
#include <pcl_hfl/filters/impl/cylindrical_coordinates.hpp>
#endif
