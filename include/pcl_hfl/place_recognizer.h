// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file place_recognizer.h Place recognition for programs, in the shape Scan Context users know: add each scan
 *  (with its pose when known) to a growing map, ask which earlier scans look like a new one, save and reload the map.
 *
 *  \code
 *  pcl_hfl::PlaceRecognizer::Options options;
 *  options.model.preset = "cs-wild-places";
 *  options.model.weights_path = "hotformerloc_cs-wild-places.pth";
 *  options.exclude_recent = 50;                   // loop closure: never match the last 50 scans
 *  pcl_hfl::PlaceRecognizer recognizer(options);
 *  for (const auto& scan : scans) {
 *    const auto descriptor = recognizer.describe(*scan);      // one network pass per scan
 *    for (const auto& m : recognizer.queryDescriptor(descriptor)) use(m.id, m.distance);
 *    recognizer.addDescriptor(descriptor, pose_of(scan));
 *  }
 *  recognizer.save("map/");                       // later: recognizer.load("map/")
 *  \endcode
 *  Not thread-safe: one thread adds and queries (queries alone are safe once nothing is being added). */
#include <cstddef>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <pcl/point_cloud.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/features/global_descriptor_estimation.h>
#include <pcl_hfl/model/model_loading.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/retrieval/descriptor_index.h>
#include <pcl_hfl/retrieval/match_report.h>
#include <pcl_hfl/retrieval/positions.h>
#include <pcl_hfl/verification/match_verifier.h>

namespace pcl_hfl {

class PlaceRecognizer {
 public:
  using Ptr = std::shared_ptr<PlaceRecognizer>;
  using ConstPtr = std::shared_ptr<const PlaceRecognizer>;

  /** Everything that decides what the recognizer computes and returns. */
  struct Options {
    ModelSource model;                  ///< preset or config file, weights (or seeded random weights), overrides
    retrieval::IndexParams index;       ///< search mode and its parameters (default exact L2)
    int batch_size = 1;                 ///< clouds per octree batch in addScans(); 1 = batch-independent descriptors
    int exclude_recent = 0;             ///< the last N added scans are never candidates (loop closure: e.g. 50)
    int top_k = 1;                      ///< matches returned when query() is given no k
    float max_distance = std::numeric_limits<float>::infinity();  ///< matches farther (L2) are dropped
    /** Verify query()'s best verify_k candidates by registration and re-rank them verified first; each Match then
     *  carries the relative pose. Scans added while this is on keep a voxelised copy of their points (saved with
     *  the map). Fixed at construction, as the model. */
    bool verify = false;
    int verify_k = 10;
    MatchVerifier::Options verification;
  };

  /** One candidate place, closest first. */
  struct Match {
    std::size_t id = 0;                           ///< the scan id returned by addScan
    std::string name;
    float distance = 0.0f;                        ///< L2 distance between the descriptors
    std::optional<retrieval::Position> position;  ///< when the scan was added with a pose
    /** With Options::verify: what registration found (the pose maps the query into this scan's frame); empty for
     *  scans without points (addDescriptor) and for queryDescriptor(). */
    std::optional<retrieval::MatchCheck> verification;
    /** With Options::verify, for a verified match of a scan added with a full pose (retrieval::positionFromPose):
     *  the query's pose in the map frame, world_T_scan * scan_T_query. Localization against a prior map. */
    std::optional<Eigen::Isometry3d> world_T_query;
  };

  /** Loads the model. \throws ModelError / IOError / FormatError (weights, config), InvalidInputError (config). */
  explicit PlaceRecognizer(const Options& options);
  ~PlaceRecognizer();
  PlaceRecognizer(PlaceRecognizer&&) noexcept;
  PlaceRecognizer& operator=(PlaceRecognizer&&) noexcept;

  const Options& getOptions() const;
  /** exclude_recent, top_k, max_distance, verify_k and the index params take effect at once; the model, verify and
   *  verification are fixed at construction. \throws InvalidInputError for negative or zero counts. */
  void setOptions(const Options& options);
  /** The identity recorded in descriptor files and saved maps. */
  const io::ModelIdentity& getModelIdentity() const;
  int getDescriptorSize() const;

  /** The global descriptor of one cloud (preprocessing as the model's config says).
   *  \throws InvalidInputError when the cloud is empty or nothing survives preprocessing. */
  std::vector<float> describe(const PointMatrix& points) const;
  template <typename PointT>
  std::vector<float> describe(const pcl::PointCloud<PointT>& cloud) const {
    return describe(toPointMatrix(cloud));
  }

  /** Adds a scan; returns its id (0, 1, 2, ... in order). An empty name becomes "scan<id>". A position with an
   *  orientation (retrieval::positionFromPose(world_T_scan)) lets verified queries return world_T_query.
   *  \throws InvalidInputError (bad cloud, a name already in the map); the map is unchanged then. */
  std::size_t addScan(const PointMatrix& points, const std::optional<retrieval::Position>& position = std::nullopt,
                      const std::string& name = std::string());
  /** For PCL clouds (PointXYZ, PointXYZI; other types with PCL_NO_PRECOMPILE). Non-finite points are skipped. */
  template <typename PointT>
  std::size_t addScan(const pcl::PointCloud<PointT>& cloud,
                      const std::optional<retrieval::Position>& position = std::nullopt,
                      const std::string& name = std::string()) {
    return addScan(toPointMatrix(cloud), position, name);
  }
  /** Many clouds in octree batches of Options::batch_size; returns their ids. `names` is empty or one per cloud.
   *  All or nothing: on an error (naming the cloud's index) nothing is added. */
  std::vector<std::size_t> addScans(const std::vector<PointMatrix>& clouds,
                                    const std::vector<std::string>& names = {});
  /** Adds a descriptor from describe() (getDescriptorSize() values). */
  std::size_t addDescriptor(const std::vector<float>& descriptor,
                            const std::optional<retrieval::Position>& position = std::nullopt,
                            const std::string& name = std::string());

  /** The best matches of a cloud among the scans added so far, except the last exclude_recent ones and those
   *  farther than max_distance. k <= 0 means Options::top_k. The cloud is not added. With Options::verify the best
   *  verify_k are registered and re-ranked (verified first) before the first k are returned. */
  std::vector<Match> query(const PointMatrix& points, int k = 0) const;
  template <typename PointT>
  std::vector<Match> query(const pcl::PointCloud<PointT>& cloud, int k = 0) const {
    return query(toPointMatrix(cloud), k);
  }
  /** The same for a descriptor from describe(). \throws InvalidInputError on a wrong size. */
  std::vector<Match> queryDescriptor(const std::vector<float>& descriptor, int k = 0) const;

  std::size_t size() const;
  std::string getName(std::size_t id) const;
  std::optional<std::size_t> find(const std::string& name) const;
  std::optional<retrieval::Position> getPosition(std::size_t id) const;
  void setPosition(std::size_t id, const retrieval::Position& position);
  /** The read-only map (e.g. for batched searches or pcl_hfl_query-style reports). */
  const retrieval::DescriptorIndex& getIndex() const;

  /** Saves the whole map into directory \p dir (created if needed) atomically: the files go to a new generation
   *  folder, then the symlink \p dir/current is switched to it in one rename, so a reader or a killed save always
   *  sees a complete map. Files: current/descriptors.desc (names + descriptors, for pcl_hfl_index / pcl_hfl_eval),
   *  current/index.hfli (with positions and search parameters, for pcl_hfl_query), current/positions.csv,
   *  current/recognizer.json (config and model identity). One writer at a time. \throws IOError. */
  void save(const std::string& dir) const;
  /** Replaces the map with the one saved in \p dir; the search settings stay this recognizer's Options.
   *  \throws ModelError when the map was made by another model (naming both identities), IOError / FormatError
   *  for a missing, corrupt or inconsistent map. The current map is kept on any error. */
  void load(const std::string& dir);
  /** The Options a map was saved with (to construct a recognizer for it). \throws IOError / FormatError. */
  static Options loadOptions(const std::string& dir);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace pcl_hfl
