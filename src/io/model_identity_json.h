// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The one JSON form of ModelIdentity, used by .desc files (binary and PCD), .hfli files and PlaceRecognizer maps.
#include <string>

#include <nlohmann/json.hpp>

#include <pcl_hfl/io/model_identity.h>

namespace pcl_hfl {
namespace io {

nlohmann::json toJson(const ModelIdentity& identity);
/** \throws FormatError naming \p where for missing or mistyped fields. */
ModelIdentity modelIdentityFromJson(const nlohmann::json& j, const std::string& where);

}  // namespace io
}  // namespace pcl_hfl
