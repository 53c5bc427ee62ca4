// SPDX-License-Identifier: BSD-3-Clause
// The training library's autograd network (LibTorch) against the official code's golden fixtures, and against the
// inference forward (no LibTorch) built from the same structure: the same parameter list, the same descriptors.
#include <algorithm>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/filters/preprocessing.h>
#include <pcl_hfl/model/hotformerloc.h>
#include <pcl_hfl/threading.h>

#include "parity_support.h"
#include "model/inference_network.h"
#include "model/inference_threads.h"
#include "model/network_structure.h"
#include "model/network_weights.h"
#include "synthetic_scenes.h"
#include "test_support.h"
#include "training/network.h"

namespace {

using pcl_hfl::ModelConfig;
using pcl_hfl::Octree;
using pcl_hfl::PointMatrix;
using pcl_hfl_test::kParityFixtures;
using Fixture = pcl_hfl_test::ParityFixture;

Fixture loadFixture(const std::string& name) { return pcl_hfl_test::loadParityFixture(name); }
Octree buildOctree(const std::map<std::string, pcl_hfl_test::Golden>& golden, int depth) {
  return pcl_hfl_test::goldenOctree(golden, depth);
}

at::Tensor tensorOf(const pcl_hfl_test::Golden& g) {
  auto t = at::empty(g.shape, at::kDouble);
  std::copy(g.values.begin(), g.values.end(), t.data_ptr<double>());
  return t.to(at::kFloat);
}

pcl_hfl::model::Tap tapOf(const at::Tensor& t) {
  const auto c = t.contiguous();
  return {c.sizes().vec(), std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel())};
}

class ModelParity : public pcl_hfl_test::ParityTest {};

TEST_P(ModelParity, AutogradIntermediatesAndDescriptorsMatchOfficial) {
  const Fixture fx = loadFixture(GetParam());
  pcl_hfl::model::HotFormerLocNet net(fx.cfg);
  pcl_hfl::model::loadWeightsFiles(*net, {fx.dir + "/weights.pth"});
  net->eval();
  for (const auto& batch : fx.batches) {
    SCOPED_TRACE(GetParam() + " " + batch);
    const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + batch + ".pt");
    const Octree octree = buildOctree(golden, fx.cfg.octree_depth);
    torch::NoGradGuard no_grad;
    pcl_hfl::model::TensorTaps taps;
    const auto desc = net->forward(pcl_hfl::model::buildTensorContext(octree, fx.cfg), &taps);
    std::map<std::string, pcl_hfl::model::Tap> plain;
    for (const auto& [name, t] : taps) plain[name] = tapOf(t);
    pcl_hfl_test::expectTapsMatchGolden(plain, golden, fx.cfg.useAdape(), GetParam() + " " + batch);

    const auto g = tensorOf(golden.at("descriptor"));
    ASSERT_EQ(desc.sizes(), g.sizes());
    const double desc_err = (desc - g).abs().max().item<double>();
    EXPECT_LT(desc_err, 1e-5);
    std::printf("[parity] %s %s: descriptor max-abs %.3g\n", GetParam().c_str(), batch.c_str(), desc_err);
  }
}

TEST_P(ModelParity, ChunkedAttentionAndConvolutionGiveTheSameDescriptors) {
  // Whole tensors against one window (dilation block), 256 conv rows per chunk, with autograd's ops.
  const Fixture fx = loadFixture(GetParam());
  pcl_hfl::model::HotFormerLocNet net(fx.cfg);
  pcl_hfl::model::loadWeightsFiles(*net, {fx.dir + "/weights.pth"});
  net->eval();
  const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + fx.batches.back() + ".pt");
  const Octree octree = buildOctree(golden, fx.cfg.octree_depth);
  const auto ctx = pcl_hfl::model::buildTensorContext(octree, fx.cfg);
  pcl_hfl::model::setChunkBytes(std::int64_t(1) << 40);
  const auto whole = net->forward(ctx);
  pcl_hfl::model::setChunkBytes(1);
  const auto chunked = net->forward(ctx);
  pcl_hfl::model::setChunkBytes(std::int64_t(1) << 20);  // the default
  EXPECT_LT((whole - chunked).abs().max().item<double>(), 1e-6);
  EXPECT_LT((chunked - tensorOf(golden.at("descriptor"))).abs().max().item<double>(), 1e-5);
}

TEST_P(ModelParity, NoGradKernelsMatchTheDifferentiablePath) {
  // Without autograd (the trainer's no-grad passes) the attention and depth-wise conv run the inference kernels.
  const Fixture fx = loadFixture(GetParam());
  pcl_hfl::model::HotFormerLocNet net(fx.cfg);
  pcl_hfl::model::loadWeightsFiles(*net, {fx.dir + "/weights.pth"});
  net->eval();
  const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + fx.batches.back() + ".pt");
  const auto ctx = pcl_hfl::model::buildTensorContext(buildOctree(golden, fx.cfg.octree_depth), fx.cfg);
  const auto reference = net->forward(ctx).detach();
  torch::NoGradGuard no_grad;
  EXPECT_LT((net->forward(ctx) - reference).abs().max().item<double>(), 1e-6);
}

INSTANTIATE_TEST_SUITE_P(Fixtures, ModelParity, ::testing::Values("tiny-cswp", "tiny-wildplaces", "tiny-oxford"),
                         [](const auto& info) {
                           std::string n = info.param;
                           std::replace(n.begin(), n.end(), '-', '_');
                           return n;
                         });

// ---- the two executors of one structure

std::vector<ModelConfig> structures() {
  std::vector<ModelConfig> configs;
  for (const char* name : {"compact.cfg", "c32.cfg"})
    configs.push_back(ModelConfig::fromFile(std::string(PCL_HFL_SOURCE_DIR) + "/share/training/" + name));
  ModelConfig relay = configs[0];  // the Wild-Places variant: relay tokens from CPE features instead of ADaPE
  relay.adape_mode = "";
  relay.validate();
  if (!relay.useAdape()) configs.push_back(relay);
  for (const std::string& preset : {"cs-wild-places", "oxford"}) configs.push_back(ModelConfig::preset(preset));
  return configs;
}

TEST(Executors, AutogradModulesRegisterTheStructuresParameters) {
  for (const ModelConfig& cfg : structures()) {
    const auto params = pcl_hfl::model::describeNetwork(cfg).parameters();
    pcl_hfl::model::HotFormerLocNet net(cfg);
    const auto named = net->named_parameters(true);
    ASSERT_EQ(named.size(), params.size());
    std::size_t i = 0;
    for (const auto& p : named) {
      EXPECT_EQ(p.key(), params[i].name) << i;
      EXPECT_EQ(p.value().sizes().vec(), params[i].shape) << p.key();
      ++i;
    }
    EXPECT_EQ(net->named_buffers(true).size(), 0u);
  }
}

TEST(Executors, InferenceForwardEqualsTheAutogradForward) {
  // Random weights of our own generator in both, several structures and batch compositions (1 to 3 clouds of
  // different sizes, so windows straddle clouds and the relay-token sequences are padded).
  pcl_hfl::setNumThreads(2);
  for (const ModelConfig& cfg : structures()) {
    SCOPED_TRACE(cfg.channels[0]);
    auto structure = pcl_hfl::model::describeNetwork(cfg);
    auto weights = pcl_hfl::model::NetworkWeights::random(structure, 11);
    pcl_hfl::model::HotFormerLocNet net(cfg);
    net->loadStateDict(pcl_hfl::model::toTensors(weights.toStateDict()));
    net->eval();
    const pcl_hfl::model::InferenceNetwork inference(std::move(structure), std::move(weights));
    for (int batch = 1; batch <= 3; ++batch) {
      std::vector<PointMatrix> clouds;
      for (int c = 0; c < batch; ++c) {
        pcl_hfl::PointMatrix p = pcl_hfl_test::syntheticScene(c + 3, 1500 + 700 * c);
        pcl_hfl::normalizeToUnitBox(p);
        clouds.push_back(p);
      }
      Octree octree(cfg.octree_depth);
      octree.build(clouds);
      const pcl_hfl::model::OctreeContext plain = pcl_hfl::model::buildOctreeContext(octree, cfg);
      at::Tensor reference;
      {
        torch::AutoGradMode grad(true);  // LibTorch's differentiable ops throughout
        reference = net->forward(pcl_hfl::model::toTensorContext(plain)).detach().contiguous();
      }
      std::vector<float> ours;
      {
        const pcl_hfl::model::InferenceThreadScope threads;
        ours = inference.descriptors(plain);
      }
      ASSERT_EQ(ours.size(), static_cast<std::size_t>(reference.numel()));
      const double err = pcl_hfl_test::maxAbsDiff(ours.data(), reference.data_ptr<float>(), ours.size());
      EXPECT_LE(err, 1e-5) << "batch " << batch;
      std::printf("[executors] c%d batch %d: max-abs %.3g\n", cfg.channels[0], batch, err);
    }
  }
}

}  // namespace
