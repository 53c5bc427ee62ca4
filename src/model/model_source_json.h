// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The one JSON form of ModelSource (PlaceRecognizer maps record how to load their model again).
#include <nlohmann/json.hpp>

#include <pcl_hfl/model/model_loading.h>

namespace pcl_hfl {

nlohmann::json toJson(const ModelSource& source);
/** \throws nlohmann::json::exception for missing or mistyped fields. */
ModelSource modelSourceFromJson(const nlohmann::json& j);

}  // namespace pcl_hfl
