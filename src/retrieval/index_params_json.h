// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The one JSON form of IndexParams, used by .hfli files and PlaceRecognizer maps.
#include <string>

#include <nlohmann/json.hpp>

#include <pcl_hfl/retrieval/index_params.h>

namespace pcl_hfl {
namespace retrieval {

nlohmann::json toJson(const IndexParams& params);
/** \throws nlohmann::json::exception for missing or mistyped fields, FormatError naming \p where for an integer
 *  field that holds no integer of its type, InvalidInputError for an unknown mode. */
IndexParams indexParamsFromJson(const nlohmann::json& j, const std::string& where = "index parameters");

}  // namespace retrieval
}  // namespace pcl_hfl
