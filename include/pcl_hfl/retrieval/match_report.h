// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file match_report.h Query results as TSV or JSON, with database names, distances and known positions. */
#include <cstddef>
#include <iosfwd>
#include <limits>
#include <string>
#include <vector>

#include <optional>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <pcl_hfl/retrieval/descriptor_index.h>

namespace pcl_hfl {
namespace retrieval {

/** What geometric verification (verification/result_verification.h) found for one match. */
struct MatchCheck {
  bool verified = false;
  double fitness = 0.0;  ///< inlier fraction of the query's structure points
  double rmse = std::numeric_limits<double>::infinity();
  Eigen::Matrix4d candidate_T_query = Eigen::Matrix4d::Identity();  ///< maps query points into the match's frame
  std::size_t rank_before = 0;  ///< 0-based rank by descriptor distance, before re-ranking
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW
};

struct QueryResult {
  std::string query;           ///< the query's name
  std::vector<Match> matches;  ///< closest first (verified first after verification)
  std::vector<MatchCheck, Eigen::aligned_allocator<MatchCheck>> checks;  ///< empty, or one per match
};

/** Searches every descriptor of `queries` (top k, batched) and drops matches farther than `max_distance`.
 *  \throws InvalidInputError when `queries` does not match the index's model or dimension. */
std::vector<QueryResult> queryIndex(const DescriptorIndex& index, const io::DescriptorSet& queries, int k,
                                    float max_distance = std::numeric_limits<float>::infinity());

/** The query's pose in the map frame, world_T_match * match_T_query, of a verified match whose entry has a full pose
 *  (Position::has_orientation); nullopt otherwise. */
std::optional<Eigen::Isometry3d> worldTQuery(const DescriptorIndex& index, const Match& match, const MatchCheck& check);

/** Where a verified result puts its query: the first match (verified ones come first) with a world_T_query. */
struct Localization {
  std::size_t rank = 0;                                          ///< 0-based, in QueryResult::matches
  Eigen::Isometry3d world_T_query = Eigen::Isometry3d::Identity();
  EIGEN_MAKE_ALIGNED_OPERATOR_NEW
};
std::optional<Localization> localize(const DescriptorIndex& index, const QueryResult& result);

/** Header `query rank name distance x y z`, one row per match, rank from 1, empty x/y/z when unknown; when the
 *  results were verified, also `verified fitness rmse tx ty tz roll pitch yaw rank_before` (metres, degrees; the
 *  pose maps the query into the match's frame; rank_before from 1) and `world_tx world_ty world_tz world_qx world_qy
 *  world_qz world_qw` (worldTQuery: the query's pose in the map frame; empty when the match is not verified or its
 *  entry has no full pose). Names are written as they are: names with tabs or line breaks are refused where they
 *  are made. */
void writeMatchesTsv(std::ostream& out, const DescriptorIndex& index, const std::vector<QueryResult>& results);

/** `[{"query":..,"matches":[{"rank":1,"name":..,"distance":..,"position":{"x":..,"y":..[,"z":..]}}]}]`
 *  (position omitted when unknown); verified results add `"verification":{"verified","fitness","rmse","rank_before",
 *  "candidate_T_query":[16 numbers, row-major],"xyz_rpy":[6]}` and, where worldTQuery gives one, `"world_T_query":[16]`. */
void writeMatchesJson(std::ostream& out, const DescriptorIndex& index, const std::vector<QueryResult>& results);

/** A TUM trajectory of the localized queries: `time tx ty tz qx qy qz qw` (17 significant digits) of localize()'s
 *  world_T_query, `times[i]` being the time of `results[i]`; queries without a localization are left out.
 *  \returns the number of lines written. \throws InvalidInputError when `times` does not have one per result. */
std::size_t writeLocalizationTum(std::ostream& out, const DescriptorIndex& index,
                                 const std::vector<QueryResult>& results, const std::vector<double>& times);

}  // namespace retrieval
}  // namespace pcl_hfl
