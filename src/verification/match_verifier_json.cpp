// SPDX-License-Identifier: BSD-3-Clause
#include "verification/match_verifier_json.h"

#include <cmath>

#include "io/json_integer.h"

namespace pcl_hfl {

namespace {
// JSON has no infinity: "no limit" is null.
nlohmann::json limit(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }
}  // namespace

nlohmann::json toJson(const MatchVerifier::Options& p) {
  return {{"initial_guess", p.initial_guess == MatchVerifier::InitialGuess::kBevCorrelation ? "bev" : "seeds"},
          {"voxel_size", p.voxel_size},
          {"coarse_voxel_size", p.coarse_voxel_size},
          {"max_points", p.max_points},
          {"max_coarse_points", p.max_coarse_points},
          {"covariance_neighbours", p.covariance_neighbours},
          {"yaw_step_deg", p.yaw_step_deg},
          {"bev_cell", p.bev_cell},
          {"bev_range", p.bev_range},
          {"max_translation", p.max_translation},
          {"num_hypotheses", p.num_hypotheses},
          {"coarse_iterations", p.coarse_iterations},
          {"coarse_correspondence_distance", p.coarse_correspondence_distance},
          {"gicp_iterations", p.gicp_iterations},
          {"max_correspondence_distance", p.max_correspondence_distance},
          {"inlier_distance", p.inlier_distance},
          {"min_fitness", p.min_fitness},
          {"max_rmse", limit(p.max_rmse)},
          {"min_constraint", p.min_constraint}};
}

MatchVerifier::Options matchVerifierParamsFromJson(const nlohmann::json& j) {
  MatchVerifier::Options p;
  p.initial_guess = j.at("initial_guess").get<std::string>() == "seeds" ? MatchVerifier::InitialGuess::kYawSeeds
                                                                        : MatchVerifier::InitialGuess::kBevCorrelation;
  p.voxel_size = j.at("voxel_size").get<double>();
  p.coarse_voxel_size = j.at("coarse_voxel_size").get<double>();
  p.max_points = io::jsonInteger<int>(j, "max_points", "match verifier parameters");
  p.max_coarse_points = io::jsonInteger<int>(j, "max_coarse_points", "match verifier parameters");
  p.covariance_neighbours = io::jsonInteger<int>(j, "covariance_neighbours", "match verifier parameters");
  p.yaw_step_deg = j.at("yaw_step_deg").get<double>();
  p.bev_cell = j.at("bev_cell").get<double>();
  p.bev_range = j.at("bev_range").get<double>();
  p.max_translation = j.at("max_translation").get<double>();
  p.num_hypotheses = io::jsonInteger<int>(j, "num_hypotheses", "match verifier parameters");
  p.coarse_iterations = io::jsonInteger<int>(j, "coarse_iterations", "match verifier parameters");
  p.coarse_correspondence_distance = j.at("coarse_correspondence_distance").get<double>();
  p.gicp_iterations = io::jsonInteger<int>(j, "gicp_iterations", "match verifier parameters");
  p.max_correspondence_distance = j.at("max_correspondence_distance").get<double>();
  p.inlier_distance = j.at("inlier_distance").get<double>();
  p.min_fitness = j.at("min_fitness").get<double>();
  p.max_rmse = j.at("max_rmse").is_null() ? std::numeric_limits<double>::infinity() : j.at("max_rmse").get<double>();
  p.min_constraint = j.at("min_constraint").get<double>();
  MatchVerifier().setOptions(p);  // range checks
  return p;
}

}  // namespace pcl_hfl
