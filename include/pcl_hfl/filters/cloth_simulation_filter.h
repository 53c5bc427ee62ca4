// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file cloth_simulation_filter.h Cloth Simulation Filter (CSF) ground removal as a pcl::FilterIndices, the thin PCL
 *  adapter of ClothSimulation (cloth_simulation.h), which holds the algorithm. */
#include <cstdint>
#include <vector>

#include <pcl/filters/filter_indices.h>
#include <pcl/point_cloud.h>

#include <pcl_hfl/filters/cloth_simulation.h>

namespace pcl_hfl {

/** Separates ground from off-ground points with the Cloth Simulation Filter (Zhang et al., Remote Sensing 2016),
 *  reproducing the reference implementation (jianboqi/CSF) label for label. Z is up.
 *
 *  CSF runs on exactly the points selected by the indices (setIndices), in that order: the cloth grid spans their
 *  bounding box. Points with a non-finite coordinate are left out before it runs and are never returned.
 *  By default filter() returns the **off-ground** points (what HOTFormerLoc keeps); setNegative(true) returns the
 *  ground. With extract_removed_indices the other class, plus the non-finite points, is in getRemovedIndices().
 *
 *  \code
 *  pcl_hfl::ClothSimulationFilter<pcl::PointXYZ> csf(true);
 *  csf.setOptions(pcl_hfl::ClothSimulationOptions::hotFormerLoc());
 *  csf.setInputCloud(cloud);
 *  pcl::PointCloud<pcl::PointXYZ> objects;
 *  csf.filter(objects);                          // off-ground points
 *  const pcl::IndicesConstPtr ground = csf.getRemovedIndices();
 *  \endcode
 *
 *  Bad input (no finite point selected, invalid parameters): PCL_ERROR and an empty output, as PCL's filters do.
 */
template <typename PointT>
class ClothSimulationFilter : public pcl::FilterIndices<PointT> {
  using Base = pcl::FilterIndices<PointT>;
  using Base::extract_removed_indices_;
  using Base::filter_name_;
  using Base::input_;
  using Base::negative_;
  using Base::removed_indices_;
  using pcl::PCLBase<PointT>::indices_;

 public:
  using Ptr = pcl::shared_ptr<ClothSimulationFilter<PointT>>;
  using ConstPtr = pcl::shared_ptr<const ClothSimulationFilter<PointT>>;

  /** Label values of classify(). */
  static constexpr std::uint8_t kOffGround = 0;
  static constexpr std::uint8_t kGround = 1;
  static constexpr std::uint8_t kInvalid = 2;  ///< non-finite point, not classified

  explicit ClothSimulationFilter(bool extract_removed_indices = false) : Base(extract_removed_indices) {
    filter_name_ = "ClothSimulationFilter";
  }

  /** All parameters at once (defaults: the reference's; ClothSimulationOptions::hotFormerLoc() for the paper's). */
  void setOptions(const ClothSimulationOptions& params) { params_ = params; }
  const ClothSimulationOptions& getOptions() const { return params_; }

  /** Cloth grid spacing in X and Y (m); default 1.0. */
  void setClothResolution(double r) { params_.cloth_resolution = r; }
  double getClothResolution() const { return params_.cloth_resolution; }
  /** Index into the reference's spring tables (0..14; above 14 fully rigid); default 3. */
  void setRigidness(int rigidness) { params_.rigidness = rigidness; }
  int getRigidness() const { return params_.rigidness; }
  /** Verlet time step; default 0.65. */
  void setTimeStep(double dt) { params_.time_step = dt; }
  double getTimeStep() const { return params_.time_step; }
  /** Maximum number of time steps; default 500. */
  void setIterations(int iterations) { params_.iterations = iterations; }
  int getIterations() const { return params_.iterations; }
  /** Ground if the vertical point-to-cloth distance is below this (m); default 0.5. */
  void setClassThreshold(double threshold) { params_.class_threshold = threshold; }
  double getClassThreshold() const { return params_.class_threshold; }
  /** The reference's slope post-processing (`bSloopSmooth`); default true. */
  void setSlopeSmoothing(bool on) { params_.slope_smoothing = on; }
  bool getSlopeSmoothing() const { return params_.slope_smoothing; }

  /** Threads for the per-point classification; 0 (default) = OpenMP's default. Results do not depend on it. */
  void setNumberOfThreads(unsigned int n) { sim_.setNumberOfThreads(n); }

  /** One label per selected index, in indices order: kGround, kOffGround or kInvalid. Empty after a PCL_ERROR. */
  void classify(std::vector<std::uint8_t>& labels);

  /** Summary of the last run (grid size, iterations, node fill counts). */
  const ClothSimulationStats& getStats() const { return stats_; }

 protected:
  void applyFilter(pcl::Indices& indices) override;

 private:
  /** Labels of the selected points into labels_; false (after a PCL_ERROR) if there is nothing to classify. */
  bool computeLabels();

  ClothSimulationOptions params_;
  ClothSimulation sim_;
  ClothSimulationStats stats_;
  std::vector<double> xyz_;
  std::vector<std::uint8_t> finite_labels_, labels_;
};

}  // namespace pcl_hfl

#ifdef PCL_NO_PRECOMPILE
#include <pcl_hfl/filters/impl/cloth_simulation_filter.hpp>
#endif
