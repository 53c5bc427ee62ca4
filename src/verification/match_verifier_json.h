// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The one JSON form of MatchVerifier::Options (PlaceRecognizer maps record how they verify).
#include <nlohmann/json.hpp>

#include <pcl_hfl/verification/match_verifier.h>

namespace pcl_hfl {

nlohmann::json toJson(const MatchVerifier::Options& params);
/** \throws nlohmann::json::exception for missing or mistyped fields, InvalidInputError for values out of range. */
MatchVerifier::Options matchVerifierParamsFromJson(const nlohmann::json& j);

}  // namespace pcl_hfl
