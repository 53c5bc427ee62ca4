#pragma once
/** \file match_report.h Query results as TSV or JSON, with database names, distances and known positions. */
#include <iosfwd>
#include <limits>
#include <string>
#include <vector>

#include <pcl_hfl/retrieval/descriptor_index.h>

namespace pcl_hfl {
namespace retrieval {

struct QueryResult {
  std::string query;           ///< the query's name
  std::vector<Match> matches;  ///< closest first
};

/** Searches every descriptor of `queries` (top k, batched) and drops matches farther than `max_distance`.
 *  \throws InvalidInputError when `queries` does not match the index's model or dimension. */
std::vector<QueryResult> queryIndex(const DescriptorIndex& index, const io::DescriptorSet& queries, int k,
                                    float max_distance = std::numeric_limits<float>::infinity());

/** Header `query rank name distance x y z`, one row per match, rank from 1, empty x/y/z when unknown. */
void writeMatchesTsv(std::ostream& out, const DescriptorIndex& index, const std::vector<QueryResult>& results);

/** `[{"query":..,"matches":[{"rank":1,"name":..,"distance":..,"position":{"x":..,"y":..[,"z":..]}}]}]`
 *  (position omitted when unknown). */
void writeMatchesJson(std::ostream& out, const DescriptorIndex& index, const std::vector<QueryResult>& results);

}  // namespace retrieval
}  // namespace pcl_hfl
