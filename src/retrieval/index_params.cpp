// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/retrieval/index_params.h>

#include <pcl_hfl/exceptions.h>

#include "io/json_integer.h"
#include "retrieval/index_params_json.h"

namespace pcl_hfl {
namespace retrieval {

const char* toString(SearchMode mode) {
  switch (mode) {
    case SearchMode::kExact: return "exact";
    case SearchMode::kKdTree: return "kdtree";
    case SearchMode::kKMeans: return "kmeans";
    case SearchMode::kInt8: return "int8";
  }
  return "?";
}

SearchMode parseSearchMode(const std::string& name) {
  for (SearchMode m : {SearchMode::kExact, SearchMode::kKdTree, SearchMode::kKMeans, SearchMode::kInt8})
    if (name == toString(m)) return m;
  throw InvalidInputError("unknown search mode '" + name + "' (use exact, kdtree, kmeans or int8)");
}

void validate(const IndexParams& p) {
  if (p.kdtree_trees < 1) throw InvalidInputError("kdtree trees must be >= 1, got " + std::to_string(p.kdtree_trees));
  if (p.kmeans_branching < 2)
    throw InvalidInputError("kmeans branching must be >= 2, got " + std::to_string(p.kmeans_branching));
  if (p.kmeans_iterations < 1 && p.kmeans_iterations != -1)
    throw InvalidInputError("kmeans iterations must be >= 1 (or -1 to converge), got " +
                            std::to_string(p.kmeans_iterations));
  if (p.checks < 1 && p.checks != -1)
    throw InvalidInputError("checks must be >= 1 (or -1 for unlimited), got " + std::to_string(p.checks));
  if (p.rerank < 1) throw InvalidInputError("rerank must be >= 1, got " + std::to_string(p.rerank));
}

nlohmann::json toJson(const IndexParams& p) {
  return {{"mode", toString(p.mode)},           {"kdtree_trees", p.kdtree_trees}, {"kmeans_branching", p.kmeans_branching},
          {"kmeans_iterations", p.kmeans_iterations}, {"checks", p.checks},   {"rerank", p.rerank},
          {"seed", p.seed}};
}

IndexParams indexParamsFromJson(const nlohmann::json& j, const std::string& where) {
  IndexParams p;
  p.mode = parseSearchMode(j.at("mode").get<std::string>());
  p.kdtree_trees = io::jsonInteger<int>(j, "kdtree_trees", where);
  p.kmeans_branching = io::jsonInteger<int>(j, "kmeans_branching", where);
  p.kmeans_iterations = io::jsonInteger<int>(j, "kmeans_iterations", where);
  p.checks = io::jsonInteger<int>(j, "checks", where);
  p.rerank = io::jsonInteger<int>(j, "rerank", where);
  p.seed = io::jsonInteger<unsigned>(j, "seed", where);
  return p;
}

}  // namespace retrieval
}  // namespace pcl_hfl
