// SPDX-License-Identifier: BSD-3-Clause
// Cloth Simulation Filter: labels, grid, fills, traces and cloth snapshots against the reference fixtures
// (../shared/fixtures/csf), PCL filter semantics (indices, negative, removed indices, non-finite points), bad input.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <pcl/common/io.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>
#include <zlib.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/filters/cloth_simulation.h>
#include <pcl_hfl/filters/cloth_simulation_filter.h>

#include "test_support.h"

namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;
using Filter = pcl_hfl::ClothSimulationFilter<pcl::PointXYZ>;

const char* const kCsfDir = "fixtures/csf";

std::string csfPath(const std::string& rel) { return pcl_hfl_test::sharedDir() + "/" + kCsfDir + "/" + rel; }

nlohmann::json fixtureJson() {
  std::ifstream in(csfPath("fixture.json"));
  return nlohmann::json::parse(in);
}

pcl_hfl::ClothSimulationOptions paramsOf(const nlohmann::json& s) {
  pcl_hfl::ClothSimulationOptions p;
  p.slope_smoothing = s.at("bSloopSmooth").get<bool>();
  p.cloth_resolution = s.at("cloth_resolution").get<double>();
  p.rigidness = s.at("rigidness").get<int>();
  p.class_threshold = s.at("class_threshold").get<double>();
  p.time_step = s.at("time_step").get<double>();
  p.iterations = s.at("interations").get<int>();
  return p;
}

Cloud::Ptr loadInput(const nlohmann::json& fixture, const std::string& name) {
  Cloud::Ptr cloud(new Cloud);
  const std::string path = pcl_hfl_test::sharedDir() + "/" + fixture.at("cases").at(name).at("input").get<std::string>();
  EXPECT_EQ(pcl::io::loadPCDFile(path, *cloud), 0) << path;
  return cloud;
}

std::vector<std::uint8_t> loadLabels(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::uint8_t> labels;
  int v;
  while (in >> v) labels.push_back(static_cast<std::uint8_t>(v));
  return labels;
}

/** Lines of a gzip text file, '#' lines skipped. */
std::vector<std::string> gzLines(const std::string& path) {
  std::vector<std::string> lines;
  gzFile f = gzopen(path.c_str(), "rb");
  if (!f) return lines;
  char buf[1024];
  while (gzgets(f, buf, sizeof(buf))) {
    if (buf[0] == '#') continue;
    lines.emplace_back(buf);
  }
  gzclose(f);
  return lines;
}

/** The value as the fixture's %f dumps print it. */
double asPrinted(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%f", v);
  return std::stod(buf);
}

std::vector<double> toXyz(const Cloud& cloud) {
  std::vector<double> xyz;
  for (const auto& p : cloud) xyz.insert(xyz.end(), {p.x, p.y, p.z});
  return xyz;
}

// Every reference label file: identical labels (the target is >= 99.5 %; a faithful implementation gets 100 %),
// and the run's grid, fills, iteration count and movable counts as recorded.
TEST(ClothSimulationFilter, MatchesEveryReferenceLabelFile) {
  PCL_HFL_REQUIRE_SHARED(std::string(kCsfDir) + "/fixture.json");
  const nlohmann::json fx = fixtureJson();
  int files = 0;
  for (const auto& [name, c] : fx.at("cases").items()) {
    const Cloud::Ptr cloud = loadInput(fx, name);
    ASSERT_EQ(cloud->size(), c.at("n_points").get<std::size_t>());
    for (const auto& [setting, run] : c.at("runs").items()) {
      SCOPED_TRACE(name + "." + setting);
      Filter csf;
      csf.setOptions(paramsOf(fx.at("settings").at(setting)));
      csf.setInputCloud(cloud);
      std::vector<std::uint8_t> labels;
      csf.classify(labels);
      const std::vector<std::uint8_t> ref = loadLabels(csfPath(run.at("labels").get<std::string>()));
      ASSERT_EQ(labels.size(), ref.size());
      std::size_t differ = 0;
      for (std::size_t k = 0; k < ref.size(); ++k) differ += labels[k] != ref[k];
      const double agreement = 1.0 - static_cast<double>(differ) / ref.size();
      std::cout << "[csf] " << name << "." << setting << ": agreement " << agreement << " (" << differ
                << " differ)\n";
      EXPECT_GE(agreement, 0.995);
      EXPECT_EQ(differ, 0u);
      const pcl_hfl::ClothSimulationStats& st = csf.getStats();
      EXPECT_EQ(st.grid_width, run.at("grid_width").get<int>());
      EXPECT_EQ(st.grid_height, run.at("grid_height").get<int>());
      const auto origin = run.at("cloth_origin_internal");
      for (int a = 0; a < 3; ++a) EXPECT_NEAR(st.origin[a], origin[a].get<double>(), 1e-9);
      EXPECT_EQ(st.nodes_with_point, run.at("nodes_with_point").get<int>());
      EXPECT_EQ(st.nodes_filled_scanline, run.at("nodes_filled_scanline").get<int>());
      EXPECT_EQ(st.nodes_filled_bfs, run.at("nodes_filled_bfs").get<int>());
      EXPECT_EQ(st.iterations_run, run.at("iterations_run").get<int>());
      EXPECT_EQ(st.early_stop, run.at("early_stop").get<bool>());
      ASSERT_FALSE(st.max_diff.empty());
      EXPECT_EQ(st.max_diff.back(), run.at("last_maxdiff").get<double>());
      EXPECT_EQ(st.movable_before_slope, run.at("movable_before_slope").get<int>());
      EXPECT_EQ(st.movable_after_slope, run.at("movable_after_slope").get<int>());
      EXPECT_EQ(st.num_ground, run.at("n_ground").get<std::size_t>());
      ++files;
    }
  }
  EXPECT_EQ(files, 9);
}

// The debug dumps of the paper setting: the stopping measure of every iteration and the cloth after iterations
// 1, 2, 3 (10) to all 17 digits, and per node the terrain, the fill kind and the cloth before and after the slope
// post-processing.
TEST(ClothSimulationFilter, ReproducesTheReferenceDebugDumps) {
  PCL_HFL_REQUIRE_SHARED(std::string(kCsfDir) + "/debug");
  const nlohmann::json fx = fixtureJson();
  for (const std::string name : {"karawatha", "samp11", "samp52"}) {
    SCOPED_TRACE(name);
    const Cloud::Ptr cloud = loadInput(fx, name);
    const std::vector<double> xyz = toXyz(*cloud);
    pcl_hfl::ClothSimulation sim(paramsOf(fx.at("settings").at("paper")));
    pcl_hfl::ClothSimulationStats st;
    pcl_hfl::ClothSimulationTrace trace;
    trace.snapshot_iterations = {1, 2, 3, 10};
    std::vector<std::uint8_t> labels(cloud->size());
    sim.classify(xyz.data(), cloud->size(), labels.data(), &st, &trace);
    const std::string prefix = csfPath("debug/" + name + ".paper");

    std::ifstream md(prefix + ".maxdiff.txt");
    std::vector<double> ref_diff;
    double v;
    while (md >> v) ref_diff.push_back(v);
    EXPECT_EQ(st.max_diff, ref_diff);
    EXPECT_NEAR(st.max_diff[0], 0.2 * std::pow(0.65, 4), 1e-12);  // gravity acts with dt^4 (spec section 6)

    for (const auto& snap : trace.snapshots) {
      const std::vector<std::string> lines = gzLines(prefix + ".iter" + std::to_string(snap.iteration) + ".txt.gz");
      if (lines.empty()) continue;
      ASSERT_EQ(lines.size(), snap.cloth_z.size()) << "iteration " << snap.iteration;
      std::size_t differ = 0;
      for (std::size_t k = 0; k < lines.size(); ++k) {
        double z;
        int mov;
        ASSERT_EQ(std::sscanf(lines[k].c_str(), "%lf %d", &z, &mov), 2);
        differ += z != snap.cloth_z[k] || mov != snap.movable[k];
      }
      EXPECT_EQ(differ, 0u) << "iteration " << snap.iteration;
    }

    const std::vector<std::string> nodes = gzLines(prefix + ".nodes.txt.gz");
    ASSERT_EQ(nodes.size(), static_cast<std::size_t>(st.grid_width) * st.grid_height);
    std::size_t terrain = 0, fill = 0, before = 0, after = 0;
    for (std::size_t k = 0; k < nodes.size(); ++k) {
      double t, cb, cf;
      int f, mb, mf;
      ASSERT_EQ(std::sscanf(nodes[k].c_str(), "%lf %d %lf %d %lf %d", &t, &f, &cb, &mb, &cf, &mf), 6);
      terrain += asPrinted(trace.terrain_z[k]) != t;
      fill += f != trace.fill[k];
      before += asPrinted(trace.cloth_z_before_slope[k]) != cb || mb != trace.movable_before_slope[k];
      after += asPrinted(trace.cloth_z_final[k]) != cf || mf != trace.movable_final[k];
    }
    EXPECT_EQ(terrain, 0u);
    EXPECT_EQ(fill, 0u);
    EXPECT_EQ(before, 0u);
    EXPECT_EQ(after, 0u);
  }
}

TEST(ClothSimulationFilter, SameLabelsWithOneAndTwoThreads) {
  PCL_HFL_REQUIRE_SHARED(std::string(kCsfDir) + "/fixture.json");
  const nlohmann::json fx = fixtureJson();
  const Cloud::Ptr cloud = loadInput(fx, "karawatha");
  std::vector<std::uint8_t> labels[2];
  for (unsigned threads : {1u, 2u}) {
    Filter csf;
    csf.setOptions(pcl_hfl::ClothSimulationOptions::hotFormerLoc());
    csf.setNumberOfThreads(threads);
    csf.setInputCloud(cloud);
    csf.classify(labels[threads - 1]);
  }
  ASSERT_EQ(labels[0].size(), cloud->size());
  EXPECT_EQ(labels[0], labels[1]);
}

/** A 60 m x 60 m plane, 0.5 m spacing, rising with `slope`, with a 10 m x 10 m flat roof 10 m above it (the plane
 *  under the roof is not seen). roof_begin: index of the first roof point. */
Cloud::Ptr planeWithBox(double slope, std::size_t* roof_begin) {
  Cloud::Ptr cloud(new Cloud);
  auto inBox = [](double x, double y) { return x >= 25 && x < 35 && y >= 25 && y < 35; };
  for (double x = 0; x < 60; x += 0.5)
    for (double y = 0; y < 60; y += 0.5)
      if (!inBox(x, y)) cloud->push_back(pcl::PointXYZ(x, y, static_cast<float>(slope * x)));
  *roof_begin = cloud->size();
  for (double x = 25; x < 35; x += 0.5)
    for (double y = 25; y < 35; y += 0.5) cloud->push_back(pcl::PointXYZ(x, y, static_cast<float>(slope * x + 10)));
  return cloud;
}

TEST(ClothSimulationFilter, PlaneIsGroundAndBoxIsNot) {
  for (const double slope : {0.0, 0.1}) {
    SCOPED_TRACE(slope);
    std::size_t roof = 0;
    const Cloud::Ptr cloud = planeWithBox(slope, &roof);
    Filter csf;
    csf.setOptions(pcl_hfl::ClothSimulationOptions::hotFormerLoc());
    csf.setInputCloud(cloud);
    std::vector<std::uint8_t> labels;
    csf.classify(labels);
    ASSERT_EQ(labels.size(), cloud->size());
    std::size_t plane_wrong = 0, roof_wrong = 0;
    for (std::size_t k = 0; k < roof; ++k) plane_wrong += labels[k] != Filter::kGround;
    for (std::size_t k = roof; k < labels.size(); ++k) roof_wrong += labels[k] != Filter::kOffGround;
    EXPECT_EQ(plane_wrong, 0u);
    EXPECT_EQ(roof_wrong, 0u);
  }
}

TEST(ClothSimulationFilter, OutputIsOffGroundNegativeIsGroundRemovedIsTheRest) {
  std::size_t roof = 0;
  const Cloud::Ptr cloud = planeWithBox(0.0, &roof);
  Filter csf(true);
  csf.setOptions(pcl_hfl::ClothSimulationOptions::hotFormerLoc());
  csf.setInputCloud(cloud);
  std::vector<std::uint8_t> labels;
  csf.classify(labels);

  pcl::Indices off_ground, ground;
  csf.filter(off_ground);
  const pcl::Indices removed_by_default = *csf.getRemovedIndices();
  csf.setNegative(true);
  csf.filter(ground);
  const pcl::Indices removed_by_negative = *csf.getRemovedIndices();
  EXPECT_EQ(off_ground, removed_by_negative);
  EXPECT_EQ(ground, removed_by_default);
  EXPECT_EQ(off_ground.size() + ground.size(), cloud->size());
  for (const auto i : off_ground) EXPECT_EQ(labels[i], Filter::kOffGround);
  for (const auto i : ground) EXPECT_EQ(labels[i], Filter::kGround);
  EXPECT_EQ(off_ground.size(), cloud->size() - roof);

  Cloud points;
  csf.setNegative(false);
  csf.filter(points);
  ASSERT_EQ(points.size(), off_ground.size());
  EXPECT_EQ(points[0].z, (*cloud)[off_ground[0]].z);
}

// CSF runs on the selected points only: same labels as on the extracted subset (its own bounding box and grid).
TEST(ClothSimulationFilter, RunsOnTheSelectedIndicesOnly) {
  std::size_t roof = 0;
  const Cloud::Ptr cloud = planeWithBox(0.1, &roof);
  pcl::IndicesPtr subset(new pcl::Indices);
  for (std::size_t k = 0; k < cloud->size(); k += 3)
    if ((*cloud)[k].x > 20) subset->push_back(static_cast<int>(k));
  Filter csf;
  csf.setOptions(pcl_hfl::ClothSimulationOptions::hotFormerLoc());
  csf.setInputCloud(cloud);
  csf.setIndices(subset);
  std::vector<std::uint8_t> on_indices;
  csf.classify(on_indices);
  const pcl_hfl::ClothSimulationStats with_indices = csf.getStats();

  Cloud::Ptr extracted(new Cloud);
  pcl::copyPointCloud(*cloud, *subset, *extracted);
  Filter alone;
  alone.setOptions(pcl_hfl::ClothSimulationOptions::hotFormerLoc());
  alone.setInputCloud(extracted);
  std::vector<std::uint8_t> on_copy;
  alone.classify(on_copy);
  EXPECT_EQ(on_indices, on_copy);
  EXPECT_EQ(with_indices.grid_width, alone.getStats().grid_width);
  EXPECT_EQ(with_indices.grid_width, 43);  // x from 20.5 to 59.5 m: floor(39) + 4

  pcl::Indices kept;
  csf.filter(kept);
  for (const auto i : kept) EXPECT_GT((*cloud)[i].x, 20.f);
}

// Non-finite points are dropped before CSF runs: the others get the labels of the cloud without them, and they are
// never returned (they are among the removed indices whichever class is kept).
TEST(ClothSimulationFilter, NonFinitePointsAreLeftOut) {
  std::size_t roof = 0;
  const Cloud::Ptr clean = planeWithBox(0.0, &roof);
  Cloud::Ptr dirty(new Cloud);
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  std::vector<std::size_t> bad;
  for (std::size_t k = 0; k < clean->size(); ++k) {
    if (k % 1000 == 0) {
      bad.push_back(dirty->size());
      dirty->push_back(k % 2000 ? pcl::PointXYZ(nan, 1, 2) : pcl::PointXYZ(5, 1, inf));
    }
    dirty->push_back((*clean)[k]);
  }
  dirty->is_dense = false;
  Filter a, b(true);
  for (Filter* f : {&a, &b}) f->setOptions(pcl_hfl::ClothSimulationOptions::hotFormerLoc());
  a.setInputCloud(clean);
  b.setInputCloud(dirty);
  std::vector<std::uint8_t> la, lb;
  a.classify(la);
  b.classify(lb);
  ASSERT_EQ(lb.size(), dirty->size());
  std::vector<std::uint8_t> lb_finite;
  std::size_t next_bad = 0;
  for (std::size_t k = 0; k < lb.size(); ++k) {
    if (next_bad < bad.size() && k == bad[next_bad]) {
      EXPECT_EQ(lb[k], Filter::kInvalid);
      ++next_bad;
    } else {
      lb_finite.push_back(lb[k]);
    }
  }
  EXPECT_EQ(la, lb_finite);
  for (const bool negative : {false, true}) {
    b.setNegative(negative);
    pcl::Indices kept;
    b.filter(kept);
    for (const auto i : kept) EXPECT_NE(lb[i], Filter::kInvalid);
    std::size_t bad_removed = 0;
    for (const auto i : *b.getRemovedIndices()) bad_removed += lb[i] == Filter::kInvalid;
    EXPECT_EQ(bad_removed, bad.size());
  }
}

TEST(ClothSimulationFilter, EmptySelectionGivesEmptyOutput) {
  Filter csf(true);
  Cloud::Ptr empty(new Cloud);
  csf.setInputCloud(empty);
  Cloud out;
  out.push_back(pcl::PointXYZ(1, 2, 3));
  csf.filter(out);
  EXPECT_TRUE(out.empty());
  std::vector<std::uint8_t> labels(3);
  csf.classify(labels);
  EXPECT_TRUE(labels.empty());

  Cloud::Ptr nans(new Cloud);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  nans->push_back(pcl::PointXYZ(nan, nan, nan));
  nans->push_back(pcl::PointXYZ(0, nan, 0));
  csf.setInputCloud(nans);
  pcl::Indices kept;
  csf.filter(kept);
  EXPECT_TRUE(kept.empty());

  std::size_t roof = 0;
  csf.setInputCloud(planeWithBox(0.0, &roof));
  csf.setIndices(pcl::IndicesPtr(new pcl::Indices));
  csf.filter(kept);
  EXPECT_TRUE(kept.empty());
}

TEST(ClothSimulationFilter, InvalidParametersGiveEmptyOutput) {
  std::size_t roof = 0;
  Filter csf;
  csf.setInputCloud(planeWithBox(0.0, &roof));
  csf.setClothResolution(0.0);
  pcl::Indices kept;
  csf.filter(kept);
  EXPECT_TRUE(kept.empty());
  csf.setClothResolution(1.0);
  csf.filter(kept);
  EXPECT_FALSE(kept.empty());
}

TEST(ClothSimulationFilter, DefaultsAreTheReferenceAndSettersReachTheParams) {
  Filter csf;
  EXPECT_EQ(csf.getClothResolution(), 1.0);
  EXPECT_EQ(csf.getRigidness(), 3);
  EXPECT_EQ(csf.getTimeStep(), 0.65);
  EXPECT_EQ(csf.getClassThreshold(), 0.5);
  EXPECT_EQ(csf.getIterations(), 500);
  EXPECT_TRUE(csf.getSlopeSmoothing());
  EXPECT_FALSE(csf.getNegative());
  csf.setClothResolution(0.5);
  csf.setRigidness(1);
  csf.setTimeStep(0.5);
  csf.setClassThreshold(0.2);
  csf.setIterations(10);
  csf.setSlopeSmoothing(false);
  const pcl_hfl::ClothSimulationOptions& p = csf.getOptions();
  EXPECT_EQ(p.cloth_resolution, 0.5);
  EXPECT_EQ(p.rigidness, 1);
  EXPECT_EQ(p.time_step, 0.5);
  EXPECT_EQ(p.class_threshold, 0.2);
  EXPECT_EQ(p.iterations, 10);
  EXPECT_FALSE(p.slope_smoothing);
  const auto paper = pcl_hfl::ClothSimulationOptions::hotFormerLoc();
  EXPECT_EQ(paper.cloth_resolution, 1.0);
  EXPECT_EQ(paper.rigidness, 2);
  EXPECT_EQ(paper.class_threshold, 0.5);
  EXPECT_TRUE(paper.slope_smoothing);
}

TEST(ClothSimulationFilter, OtherPointTypesGiveTheSameLabels) {
  std::size_t roof = 0;
  const Cloud::Ptr cloud = planeWithBox(0.1, &roof);
  pcl::PointCloud<pcl::PointXYZI>::Ptr xyzi(new pcl::PointCloud<pcl::PointXYZI>);
  pcl::PointCloud<pcl::PointXYZRGB>::Ptr xyzrgb(new pcl::PointCloud<pcl::PointXYZRGB>);
  pcl::copyPointCloud(*cloud, *xyzi);
  pcl::copyPointCloud(*cloud, *xyzrgb);
  std::vector<std::uint8_t> a, b, c;
  Filter fa;
  fa.setInputCloud(cloud);
  fa.classify(a);
  pcl_hfl::ClothSimulationFilter<pcl::PointXYZI> fb;
  fb.setInputCloud(xyzi);
  fb.classify(b);
  pcl_hfl::ClothSimulationFilter<pcl::PointXYZRGB> fc;
  fc.setInputCloud(xyzrgb);
  fc.classify(c);
  EXPECT_EQ(a, b);
  EXPECT_EQ(a, c);
}

TEST(ClothSimulation, BadInputThrows) {
  pcl_hfl::ClothSimulation sim;
  std::vector<std::uint8_t> labels(2);
  std::vector<double> xyz = {0, 0, 0, 1, 1, 1};
  EXPECT_THROW(sim.classify(xyz.data(), 0, labels.data()), pcl_hfl::InvalidInputError);
  xyz[4] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(sim.classify(xyz.data(), 2, labels.data()), pcl_hfl::InvalidInputError);
  xyz[4] = 1;
  EXPECT_NO_THROW(sim.classify(xyz.data(), 2, labels.data()));
  xyz[3] = 1e12;  // a 1e12 m wide cloth
  EXPECT_THROW(sim.classify(xyz.data(), 2, labels.data()), pcl_hfl::InvalidInputError);
  xyz[3] = 1;
  pcl_hfl::ClothSimulationOptions p;
  p.rigidness = -1;
  sim.setOptions(p);
  EXPECT_THROW(sim.classify(xyz.data(), 2, labels.data()), pcl_hfl::InvalidInputError);
  p = pcl_hfl::ClothSimulationOptions();
  p.time_step = std::numeric_limits<double>::infinity();
  sim.setOptions(p);
  EXPECT_THROW(sim.classify(xyz.data(), 2, labels.data()), pcl_hfl::InvalidInputError);
  p = pcl_hfl::ClothSimulationOptions();
  p.iterations = 0;  // no simulation: the cloth stays at its start, 0.05 below the lowest point
  sim.setOptions(p);
  pcl_hfl::ClothSimulationStats st;
  sim.classify(xyz.data(), 2, labels.data(), &st);
  EXPECT_EQ(st.iterations_run, 0);
  EXPECT_EQ(labels[0], 1);
  EXPECT_EQ(labels[1], 0);
}

}  // namespace
