// Parity of the LibTorch network with the official HOTFormerLoc code: layer-by-layer intermediates and descriptors
// of the golden fixtures (produced by the official code, spec §0), starting from the fixtures' prepared clouds.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/model/hotformerloc.h>
#include <pcl_hfl/threading.h>

#include "model/network.h"
#include "fixture_support.h"

namespace {

using pcl_hfl::ModelConfig;
using pcl_hfl::Octree;
using pcl_hfl::PointMatrix;

const std::string kFixtures = "fixtures/hotformerloc";

struct Fixture {
  std::string dir;
  ModelConfig cfg;
  std::vector<std::string> batches;
};

Fixture loadFixture(const std::string& name) {
  const pcl_hfl_test::Fixture f = pcl_hfl_test::loadFixture(name);
  Fixture fx;
  fx.dir = f.dir;
  fx.cfg = ModelConfig::fromFile(fx.dir + "/model.cfg");
  fx.cfg.octree_depth = f.octree_depth;
  fx.cfg.normalize_points = f.normalize_points;
  fx.cfg.validate();
  EXPECT_EQ(fx.cfg.coordinates, f.coordinates);
  for (const auto& b : f.batches) fx.batches.push_back(b.first);
  return fx;
}

Octree buildOctree(const std::map<std::string, at::Tensor>& golden, int depth) {
  std::vector<PointMatrix> clouds;
  for (int j = 0; golden.count("prepared_cloud" + std::to_string(j)); ++j) {
    const auto t = golden.at("prepared_cloud" + std::to_string(j)).contiguous();
    PointMatrix m(t.size(0), 3);
    std::copy(t.data_ptr<float>(), t.data_ptr<float>() + t.numel(), m.data());
    clouds.push_back(std::move(m));
  }
  Octree octree(depth);
  octree.build(clouds);
  return octree;
}

/** Max abs difference relative to the golden tensor's scale (at least 1). Relay-token tensors of the official code
 *  also hold pure-padding windows, which this implementation never computes: compare the rows both have. */
double relativeError(const at::Tensor& mine, const at::Tensor& golden) {
  at::Tensor g = golden.to(at::kFloat);
  if (mine.dim() == 2 && g.dim() == 2 && mine.size(0) < g.size(0)) g = g.narrow(0, 0, mine.size(0));
  EXPECT_EQ(mine.sizes(), g.sizes());
  if (mine.sizes() != g.sizes()) return INFINITY;
  const double scale = std::max(1.0, g.abs().max().item<double>());
  return (mine - g).abs().max().item<double>() / scale;
}

class ModelParity : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    PCL_HFL_REQUIRE_SHARED(kFixtures + "/" + GetParam() + "/weights.pth");
    pcl_hfl::setNumThreads(0);
  }
};

TEST_P(ModelParity, IntermediatesAndDescriptorsMatchOfficial) {
  const Fixture fx = loadFixture(GetParam());
  pcl_hfl::model::HotFormerLocNet net(fx.cfg);
  pcl_hfl::model::loadWeightsFile(*net, fx.dir + "/weights.pth");
  net->eval();
  for (const auto& batch : fx.batches) {
    SCOPED_TRACE(GetParam() + " " + batch);
    const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + batch + ".pt");
    const Octree octree = buildOctree(golden, fx.cfg.octree_depth);
    c10::InferenceMode guard;
    pcl_hfl::model::Taps taps;
    const auto desc = net->forward(pcl_hfl::model::buildOctreeContext(octree, fx.cfg), &taps);

    int compared = 0;
    double worst = 0;
    std::string worst_name;
    for (const auto& [name, tensor] : taps) {
      if (name == "descriptor" || !golden.count(name)) continue;
      const double err = relativeError(tensor, golden.at(name));
      EXPECT_LT(err, 1e-4) << name;
      if (err > worst) worst = err, worst_name = name;
      ++compared;
    }
    // Every module family must have been checked, not just whatever happened to share a name.
    for (const char* key : {"stem_out", "octf_block0_out#0", "octf_downsample_out", "pyramid_downsample0_out",
                            "relay_token_init_pre_adape_call0", "rtsa0_out[depth" , "hosa_level2_block1_out#1",
                            "attpool0_out", "mixer_out"}) {
      const bool found = std::any_of(taps.begin(), taps.end(), [&](const auto& kv) {
        return kv.first.rfind(key, 0) == 0 && golden.count(kv.first);
      });
      EXPECT_TRUE(found) << key;
    }
    if (fx.cfg.useAdape()) EXPECT_TRUE(golden.count("adape_out_call0") && taps.count("adape_out_call0"));

    const auto& g = golden.at("descriptor");
    ASSERT_EQ(desc.sizes(), g.sizes());
    const double desc_err = (desc - g).abs().max().item<double>();
    EXPECT_LT(desc_err, 1e-5);
    std::printf("[parity] %s %s: %d intermediates, worst %.3g (%s), descriptor max-abs %.3g\n", GetParam().c_str(),
                batch.c_str(), compared, worst, worst_name.c_str(), desc_err);
  }
}

TEST_P(ModelParity, ChunkedAttentionAndConvolutionGiveTheSameDescriptors) {
  // Whole tensors against one window (dilation block), 256 conv/MLP rows per chunk.
  const Fixture fx = loadFixture(GetParam());
  pcl_hfl::model::HotFormerLocNet net(fx.cfg);
  pcl_hfl::model::loadWeightsFile(*net, fx.dir + "/weights.pth");
  net->eval();
  const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + fx.batches.back() + ".pt");
  const Octree octree = buildOctree(golden, fx.cfg.octree_depth);
  c10::InferenceMode guard;
  const auto ctx = pcl_hfl::model::buildOctreeContext(octree, fx.cfg);
  pcl_hfl::model::setChunkBytes(std::int64_t(1) << 40);
  const auto whole = net->forward(ctx);
  pcl_hfl::model::setChunkBytes(1);
  const auto chunked = net->forward(ctx);
  pcl_hfl::model::setChunkBytes(std::int64_t(1) << 20);  // the default
  EXPECT_LT((whole - chunked).abs().max().item<double>(), 1e-6);
  EXPECT_LT((chunked - golden.at("descriptor")).abs().max().item<double>(), 1e-5);
}

TEST_P(ModelParity, FacadeMatchesAndCheckpointGivesSameWeights) {
  const Fixture fx = loadFixture(GetParam());
  const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + fx.batches.back() + ".pt");
  const Octree octree = buildOctree(golden, fx.cfg.octree_depth);

  pcl_hfl::HotFormerLoc from_pth(fx.cfg), from_ckpt(fx.cfg);
  const auto random = from_pth.computeDescriptors(octree);
  from_pth.loadWeights(fx.dir + "/weights.pth");
  from_ckpt.loadWeights(fx.dir + "/weights.ckpt");
  const auto a = from_pth.computeDescriptors(octree);
  const auto b = from_ckpt.computeDescriptors(octree);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, random);

  const auto& g = golden.at("descriptor");
  ASSERT_EQ(a.size(), static_cast<std::size_t>(g.numel()));
  ASSERT_EQ(from_pth.getDescriptorSize(), g.size(1));
  const auto gc = g.contiguous();
  for (std::size_t i = 0; i < a.size(); ++i) ASSERT_NEAR(a[i], gc.data_ptr<float>()[i], 1e-5) << i;

  const auto levels = from_pth.computeLocalFeatures(octree);
  ASSERT_EQ(levels.size(), static_cast<std::size_t>(fx.cfg.num_pyramid_levels));
  for (std::size_t j = 0; j < levels.size(); ++j) {
    EXPECT_EQ(levels[j].depth, fx.cfg.getPyramidDepth(static_cast<int>(j)));
    EXPECT_EQ(levels[j].channels, fx.cfg.channels[1]);
    const auto last = golden.at("hosa_level" + std::to_string(j) + "_block" +
                                std::to_string(fx.cfg.num_blocks[1] - 1) + "_out#0").contiguous();
    ASSERT_EQ(levels[j].features.size(), static_cast<std::size_t>(last.numel()));
    const auto mine = at::from_blob(const_cast<float*>(levels[j].features.data()), last.sizes(), at::kFloat);
    EXPECT_LT(relativeError(mine, last), 1e-4);
  }
}

TEST_P(ModelParity, OctreeOfAnotherDepthIsRejected) {
  const Fixture fx = loadFixture(GetParam());
  const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_b1.pt");
  const Octree octree = buildOctree(golden, fx.cfg.octree_depth + 1);
  pcl_hfl::HotFormerLoc model(fx.cfg);
  EXPECT_THROW(model.computeDescriptors(octree), pcl_hfl::InvalidInputError);
}

INSTANTIATE_TEST_SUITE_P(Fixtures, ModelParity, ::testing::Values("tiny-cswp", "tiny-wildplaces", "tiny-oxford"),
                         [](const auto& info) {
                           std::string n = info.param;
                           std::replace(n.begin(), n.end(), '-', '_');
                           return n;
                         });

}  // namespace
