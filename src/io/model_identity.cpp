// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/io/model_identity.h>

#include <pcl_hfl/exceptions.h>

#include "io/model_identity_json.h"
#include "io/reader_guard.h"

namespace pcl_hfl {
namespace io {

std::string ModelIdentity::toString() const {
  return "preset=" + (preset.empty() ? std::string("-") : preset) + " config=" + config_hash +
         " weights=" + weights_hash + " preprocessing=" + preprocessing + " precision=" + precision;
}

nlohmann::json toJson(const ModelIdentity& m) {
  return {{"preset", m.preset},
          {"config_hash", m.config_hash},
          {"weights_hash", m.weights_hash},
          {"preprocessing", m.preprocessing},
          {"precision", m.precision}};
}

ModelIdentity modelIdentityFromJson(const nlohmann::json& j, const std::string& where) {
  try {
    ModelIdentity m;
    m.preset = j.at("preset").get<std::string>();
    m.config_hash = j.at("config_hash").get<std::string>();
    m.weights_hash = j.at("weights_hash").get<std::string>();
    m.preprocessing = j.at("preprocessing").get<std::string>();
    m.precision = j.value("precision", std::string("fp32"));  // absent before pcl_hfl 0.3: every model was fp32
    return m;
  } catch (const nlohmann::json::exception& e) {
    throw FormatError(where + ": bad model identity (" + clipped(e.what(), 100) + ")");
  }
}

}  // namespace io
}  // namespace pcl_hfl
