// SPDX-License-Identifier: BSD-3-Clause
// The full-size network of every preset has exactly the official state_dict (names, shapes, order; spec §4 and
// spec/state_dicts/*.tsv), the official parameter counts, and loads weights strictly.
#include <algorithm>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/model/hotformerloc.h>

#include "training/network.h"
#include "test_support.h"

namespace {

using pcl_hfl::ModelConfig;
using pcl_hfl::model::HotFormerLocNet;

std::string shapeOf(const at::Tensor& t) {
  std::ostringstream os;
  os << "(";
  for (int64_t i = 0; i < t.dim(); ++i) os << (i ? ", " : "") << t.size(i);
  os << (t.dim() == 1 ? ",)" : ")");
  return os.str();
}

/** Parameter count per part of the model, grouped as in spec §4's table. */
std::map<std::string, int64_t> partCounts(HotFormerLocNet& net) {
  const std::vector<std::pair<std::string, std::string>> parts = {
      {"backbone.backbone.patch_embed.", "patch_embed"},
      {"backbone.backbone.octf_stage.", "octf_stage"},
      {"backbone.backbone.downsample.", "downsample"},
      {"backbone.backbone.hotf_stage.hosa_blocks.", "hosa_blocks"},
      {"backbone.backbone.hotf_stage.rtsa_blocks.", "rtsa_blocks"},
      {"backbone.backbone.hotf_stage.rt_adape.", "rt_adape"},
      {"backbone.backbone.hotf_stage.relay_tokeniser.", "relay_tokeniser"},
      {"backbone.backbone.hotf_stage.downsamples.", "hotf_downsamples"},
      {"pooling.pooling.", "pooling"}};
  std::map<std::string, int64_t> counts;
  for (const auto& p : net->named_parameters(true)) {
    for (const auto& [prefix, part] : parts)
      if (p.key().rfind(prefix, 0) == 0) counts[part] += p.value().numel();
    counts["total"] += p.value().numel();
  }
  return counts;
}

struct PresetCase {
  std::string name;
  std::map<std::string, int64_t> counts;  // spec §4, measured by instantiating the official model
};

class PresetStateDict : public ::testing::TestWithParam<PresetCase> {};

TEST_P(PresetStateDict, NamesShapesAndOrderMatchOfficial) {
  const auto& pc = GetParam();
  PCL_HFL_REQUIRE_SHARED("spec/state_dicts/" + pc.name + ".tsv");
  HotFormerLocNet net(ModelConfig::preset(pc.name));
  std::ifstream tsv(pcl_hfl_test::sharedDir() + "/spec/state_dicts/" + pc.name + ".tsv");
  std::vector<std::pair<std::string, std::string>> expected;
  for (std::string line; std::getline(tsv, line);) {
    if (line.empty()) continue;
    const auto tab = line.find('\t');
    expected.emplace_back(line.substr(0, tab), line.substr(tab + 1));
  }
  const auto params = net->named_parameters(true);
  ASSERT_EQ(params.size(), expected.size());
  for (std::size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ(params[i].key(), expected[i].first) << "entry " << i;
    EXPECT_EQ(shapeOf(params[i].value()), expected[i].second) << expected[i].first;
  }
  EXPECT_TRUE(net->named_buffers(true).is_empty());
}

TEST_P(PresetStateDict, ParameterCountsMatchOfficial) {
  const auto& pc = GetParam();
  HotFormerLocNet net(ModelConfig::preset(pc.name));
  auto counts = partCounts(net);
  for (const auto& [part, n] : pc.counts) EXPECT_EQ(counts[part], n) << part;
  // Parts absent from the preset (rt_adape vs relay_tokeniser) must be absent from the model too.
  for (const auto& [part, n] : counts) EXPECT_TRUE(pc.counts.count(part)) << part << " = " << n;
}

const std::map<std::string, int64_t> kCommon = {{"patch_embed", 638304}, {"downsample", 262912},
                                                {"rtsa_blocks", 7897600}, {"hotf_downsamples", 1050112}};

std::map<std::string, int64_t> with(std::map<std::string, int64_t> extra) {
  extra.insert(kCommon.begin(), kCommon.end());
  return extra;
}

INSTANTIATE_TEST_SUITE_P(
    Presets, PresetStateDict,
    ::testing::Values(
        PresetCase{"cs-wild-places", with({{"octf_stage", 822720}, {"hosa_blocks", 24063840}, {"rt_adape", 68352},
                                           {"pooling", 567336}, {"total", 35371176}})},
        PresetCase{"wild-places", with({{"octf_stage", 818976}, {"hosa_blocks", 24026400},
                                        {"relay_tokeniser", 7424}, {"pooling", 611396}, {"total", 35313124}})},
        PresetCase{"oxford", with({{"octf_stage", 818976}, {"hosa_blocks", 24026400}, {"rt_adape", 68352},
                                   {"pooling", 567336}, {"total", 35329992}})},
        PresetCase{"cs-campus3d", with({{"octf_stage", 822720}, {"hosa_blocks", 24063840}, {"rt_adape", 68352},
                                        {"pooling", 611396}, {"total", 35415236}})}),
    [](const auto& info) {
      std::string n = info.param.name;
      std::replace(n.begin(), n.end(), '-', '_');
      return n;
    });

// ---- strict loading ----

ModelConfig tinyConfig() {
  ModelConfig cfg = ModelConfig::preset("cs-wild-places");
  cfg.channels = {16, 32};
  cfg.num_blocks = {2, 2};
  cfg.num_heads = {2, 4};
  cfg.feature_size = 32;
  cfg.patch_size = 16;
  cfg.validate();
  return cfg;
}

pcl_hfl::model::StateDict stateOf(HotFormerLocNet& net) {
  pcl_hfl::model::StateDict sd;
  for (const auto& p : net->named_parameters(true)) sd.push_back({p.key(), p.value().detach().clone()});
  return sd;
}

void expectModelError(HotFormerLocNet& net, const pcl_hfl::model::StateDict& sd, const std::string& needle) {
  try {
    net->loadStateDict(sd);
    ADD_FAILURE() << "no ModelError for " << needle;
  } catch (const pcl_hfl::ModelError& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST(ModelLoading, RoundTripCopiesEveryTensor) {
  HotFormerLocNet a(tinyConfig()), b(tinyConfig());
  a->initialise(1);
  b->initialise(2);
  b->loadStateDict(stateOf(a));
  const auto pa = a->named_parameters(true), pb = b->named_parameters(true);
  for (std::size_t i = 0; i < pa.size(); ++i) EXPECT_TRUE(pa[i].value().equal(pb[i].value())) << pa[i].key();
}

TEST(ModelLoading, InitialisationIsSeeded) {
  HotFormerLocNet a(tinyConfig()), b(tinyConfig()), c(tinyConfig());
  a->initialise(7);
  b->initialise(7);
  c->initialise(8);
  const auto pa = a->named_parameters(true), pb = b->named_parameters(true), pc = c->named_parameters(true);
  for (std::size_t i = 0; i < pa.size(); ++i) EXPECT_TRUE(pa[i].value().equal(pb[i].value())) << pa[i].key();
  EXPECT_FALSE(pa[0].value().equal(pc[0].value()));
}

TEST(ModelLoading, MissingUnexpectedAndMisShapedKeysAreErrors) {
  HotFormerLocNet net(tinyConfig());
  const auto good = stateOf(net);
  const std::string key = "backbone.backbone.hotf_stage.rtsa_blocks.1.mlp.fc1.bias";

  auto missing = good;
  missing.erase(std::remove_if(missing.begin(), missing.end(), [&](const auto& nt) { return nt.name == key; }),
                missing.end());
  expectModelError(net, missing, "lacks key '" + key + "'");

  auto extra = good;
  extra.push_back({"backbone.backbone.hotf_stage.rt_gamma_propagate", at::zeros({32})});
  expectModelError(net, extra, "unexpected key 'backbone.backbone.hotf_stage.rt_gamma_propagate'");

  auto shaped = good;
  for (auto& nt : shaped)
    if (nt.name == key) nt.tensor = at::zeros({nt.tensor.size(0) + 1});
  expectModelError(net, shaped, "'" + key + "' has shape (129)");

  // A state dict of another preset (ADaPE vs relay-token CPE) is rejected, not partially loaded.
  ModelConfig wp = tinyConfig();
  wp.adape_mode.clear();
  HotFormerLocNet other(wp);
  expectModelError(other, good, "lacks key 'backbone.backbone.hotf_stage.relay_tokeniser.cpe.conv.weights'");
}

TEST(ModelLoading, FacadeReportsUnreadableFiles) {
  pcl_hfl::HotFormerLoc model(tinyConfig());
  EXPECT_EQ(model.getDescriptorSize(), 256);
  EXPECT_THROW(model.loadWeights("/nonexistent/weights.pth"), pcl_hfl::IOError);
}

}  // namespace
