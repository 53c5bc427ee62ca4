// Parity of the LibTorch network with the official HOTFormerLoc code: layer-by-layer intermediates and descriptors
// of the golden fixtures (produced by the official code, spec §0), starting from the fixtures' prepared clouds.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <vector>

#include <dlfcn.h>

#include <gtest/gtest.h>
#include <torch/csrc/autograd/grad_mode.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/model/hotformerloc.h>
#include <pcl_hfl/model/model_loading.h>
#include <pcl_hfl/threading.h>

#include "model/inference_kernels.h"
#include "model/network.h"
#include "model/torch_threads.h"
#include "fixture_support.h"
#include "test_support.h"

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
  pcl_hfl::model::loadWeightsFiles(*net, {fx.dir + "/weights.pth"});
  net->eval();
  for (const auto& batch : fx.batches) {
    SCOPED_TRACE(GetParam() + " " + batch);
    const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + batch + ".pt");
    const Octree octree = buildOctree(golden, fx.cfg.octree_depth);
    c10::InferenceMode guard;
    const pcl_hfl::model::InferenceThreadScope threads;  // the inference kernels, as HotFormerLoc runs them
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
  pcl_hfl::model::loadWeightsFiles(*net, {fx.dir + "/weights.pth"});
  net->eval();
  const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + fx.batches.back() + ".pt");
  const Octree octree = buildOctree(golden, fx.cfg.octree_depth);
  c10::InferenceMode guard;
  const pcl_hfl::model::InferenceThreadScope threads;  // the inference kernels, as HotFormerLoc runs them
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

TEST_P(ModelParity, InferenceKernelsMatchTheDifferentiablePath) {
  // Inference runs fused kernels (depth-wise conv, biased softmax); with autograd on, the LibTorch ops of training.
  const Fixture fx = loadFixture(GetParam());
  pcl_hfl::model::HotFormerLocNet net(fx.cfg);
  pcl_hfl::model::loadWeightsFiles(*net, {fx.dir + "/weights.pth"});
  net->eval();
  const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + fx.batches.back() + ".pt");
  const auto ctx = pcl_hfl::model::buildOctreeContext(buildOctree(golden, fx.cfg.octree_depth), fx.cfg);
  const auto reference = net->forward(ctx).detach();
  c10::InferenceMode guard;
  const pcl_hfl::model::InferenceThreadScope threads;  // the inference kernels, as HotFormerLoc runs them
  EXPECT_LT((net->forward(ctx) - reference).abs().max().item<double>(), 1e-6);
}

TEST_P(ModelParity, LoadingWithoutRandomInitialisationGivesTheSameWeights) {
  const Fixture fx = loadFixture(GetParam());
  const std::string weights = fx.dir + "/weights.pth";
  pcl_hfl::HotFormerLoc drawn(fx.cfg, 3);
  drawn.loadWeights(weights);
  const pcl_hfl::HotFormerLoc direct = pcl_hfl::HotFormerLoc::fromWeights(fx.cfg, weights);
  const pcl_hfl_test::TempDir tmp;
  drawn.saveWeights(tmp.file("drawn.pth"));
  direct.saveWeights(tmp.file("direct.pth"));
  EXPECT_TRUE(pcl_hfl::io::readFile(tmp.file("drawn.pth")) == pcl_hfl::io::readFile(tmp.file("direct.pth")));
  const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + fx.batches.back() + ".pt");
  const Octree octree = buildOctree(golden, fx.cfg.octree_depth);
  EXPECT_EQ(drawn.computeDescriptors(octree), direct.computeDescriptors(octree));
}

/** Allows bf16 on CPUs without bf16 instructions (emulated by oneDNN) for the scope, as users can to check it. */
class Bf16Emulation {
 public:
  Bf16Emulation() { ::setenv("PCL_HFL_BF16_EMULATION", "1", 1); }
  ~Bf16Emulation() { ::unsetenv("PCL_HFL_BF16_EMULATION"); }
};

double cosine(const float* a, const float* b, std::size_t n) {
  double ab = 0, aa = 0, bb = 0;
  for (std::size_t i = 0; i < n; ++i) ab += double(a[i]) * b[i], aa += double(a[i]) * a[i], bb += double(b[i]) * b[i];
  return ab / std::sqrt(aa * bb);
}

TEST_P(ModelParity, Bf16DescriptorsAgreeWithFloat32) {
  const Fixture fx = loadFixture(GetParam());
  const Bf16Emulation emulation;
  pcl_hfl::HotFormerLoc model = pcl_hfl::HotFormerLoc::fromWeights(fx.cfg, fx.dir + "/weights.pth");
  for (const auto& batch : fx.batches) {
    const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + batch + ".pt");
    const Octree octree = buildOctree(golden, fx.cfg.octree_depth);
    model.setPrecision(pcl_hfl::Precision::kFloat32);
    const auto fp32 = model.computeDescriptors(octree);
    model.setPrecision(pcl_hfl::Precision::kBFloat16);
    const auto bf16 = model.computeDescriptors(octree);
    EXPECT_NE(fp32, bf16);  // bf16 really ran
    const std::size_t dim = static_cast<std::size_t>(model.getDescriptorSize());
    for (std::size_t c = 0; c * dim < fp32.size(); ++c) {
      const double cos = cosine(fp32.data() + c * dim, bf16.data() + c * dim, dim);
      EXPECT_GE(cos, 0.999) << batch << " cloud " << c;
      std::printf("[bf16] %s %s cloud %zu: cosine to fp32 %.6f\n", GetParam().c_str(), batch.c_str(), c, cos);
    }
  }
}

TEST_P(ModelParity, OctreeOfAnotherDepthIsRejected) {
  const Fixture fx = loadFixture(GetParam());
  const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_b1.pt");
  const Octree octree = buildOctree(golden, fx.cfg.octree_depth + 1);
  pcl_hfl::HotFormerLoc model(fx.cfg);
  EXPECT_THROW(model.computeDescriptors(octree), pcl_hfl::InvalidInputError);
}

TEST(Precision, Bf16IsRefusedWithoutBf16Instructions) {
  if (pcl_hfl::cpuHasBf16()) GTEST_SKIP() << "this CPU has AVX512_BF16: nothing to refuse";
  pcl_hfl::ModelSource source;
  source.preset = "cs-wild-places";
  source.random_weights = true;
  source.precision = pcl_hfl::Precision::kBFloat16;
  try {  // refused before the network is built, for its precision
    pcl_hfl::loadModel(source);
    ADD_FAILURE() << "bf16 accepted on a CPU without AVX512_BF16";
  } catch (const pcl_hfl::ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("AVX512_BF16"), std::string::npos) << e.what();
  }
  PCL_HFL_REQUIRE_SHARED(kFixtures + "/tiny-cswp/weights.pth");
  pcl_hfl::HotFormerLoc model(loadFixture("tiny-cswp").cfg);
  try {
    model.setPrecision(pcl_hfl::Precision::kBFloat16);
    FAIL() << "bf16 accepted on a CPU without bf16 instructions";
  } catch (const pcl_hfl::ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("AVX512_BF16"), std::string::npos) << e.what();
  }
  EXPECT_EQ(model.getPrecision(), pcl_hfl::Precision::kFloat32);
}

TEST(Precision, IsPartOfTheModelIdentity) {
  pcl_hfl::ModelSource source;
  source.preset = "cs-wild-places";
  source.random_weights = true;
  const auto fp32 = pcl_hfl::modelIdentity(source);
  source.precision = pcl_hfl::Precision::kBFloat16;
  const auto bf16 = pcl_hfl::modelIdentity(source);
  EXPECT_EQ(fp32.precision, "fp32");
  EXPECT_EQ(bf16.precision, "bf16");
  EXPECT_NE(fp32, bf16);
  EXPECT_EQ(pcl_hfl::parsePrecision(pcl_hfl::toString(pcl_hfl::Precision::kBFloat16)), pcl_hfl::Precision::kBFloat16);
  EXPECT_THROW(pcl_hfl::parsePrecision("fp16"), pcl_hfl::InvalidInputError);
}

TEST(Precision, WeightsDigestIsVersioned) {
  PCL_HFL_REQUIRE_SHARED(kFixtures + "/tiny-cswp/weights.pth");
  const pcl_hfl_test::Fixture f = pcl_hfl_test::loadFixture("tiny-cswp");
  pcl_hfl::ModelSource source;
  source.config_path = f.dir + "/model.cfg";
  source.weights_path = f.dir + "/weights.pth";
  source.octree_depth = f.octree_depth;
  source.normalize_points = f.normalize_points;
  EXPECT_EQ(pcl_hfl::modelIdentity(source).weights_hash.rfind("xxh3-64:", 0), 0u);
}

INSTANTIATE_TEST_SUITE_P(Fixtures, ModelParity, ::testing::Values("tiny-cswp", "tiny-wildplaces", "tiny-oxford"),
                         [](const auto& info) {
                           std::string n = info.param;
                           std::replace(n.begin(), n.end(), '-', '_');
                           return n;
                         });

}  // namespace

// The inference products and the fused MLP against LibTorch's ops, on shapes that exercise the row splits, the
// blocks and their remainders, missing convolution neighbours and the GELU's whole range.
TEST(InferenceKernels, ProductsMlpAndConvolutionMatchLibTorch) {
  pcl_hfl::setNumThreads(2);
  torch::NoGradGuard no_grad;
  const pcl_hfl::model::InferenceThreadScope threads;  // the kernels' row splits over both threads
  ASSERT_EQ(pcl_hfl::model::kernelThreads(), 2);
  at::manual_seed(5);
  const auto x = at::randn({301, 48}) * 3.0;  // GELU sees -15 .. 15
  const auto w1 = at::randn({96, 48}) * 0.2, b1 = at::randn({96}), w2 = at::randn({40, 96}) * 0.2, b2 = at::randn({40});
  const auto skip = at::randn({301, 40});
  auto maxAbs = [](const at::Tensor& a, const at::Tensor& b) { return (a - b).abs().max().item<double>(); };
  EXPECT_LT(maxAbs(pcl_hfl::model::linear(x, w1, b1), at::linear(x, w1, b1)), 1e-5);
  EXPECT_LT(maxAbs(pcl_hfl::model::linear(x, w1, at::Tensor()), at::linear(x, w1)), 1e-5);
  const auto reference = skip + at::linear(at::gelu(at::linear(x, w1, b1)), w2, b2);
  EXPECT_LT(maxAbs(pcl_hfl::model::mlp(x, w1, b1, w2, b2, skip), reference), 1e-5);
  EXPECT_LT(maxAbs(pcl_hfl::model::mlp(x, w1, b1, w2, b2, at::Tensor()), reference - skip), 1e-5);
  const auto g = at::linspace(-12.0, 12.0, 4801).view({-1, 1});
  const auto eye = at::ones({1, 1});
  const auto gelu = pcl_hfl::model::mlp(g, eye, at::zeros({1}), eye, at::zeros({1}), at::Tensor());
  EXPECT_LT(((gelu - at::gelu(g)).abs() / g.abs().clamp_min(1.0)).max().item<double>(), 2e-7);  // ~ float rounding

  // ocnn's convolution: 27 neighbours per row, every 7th missing (the value N).
  const std::int64_t N = 200, C = 8, rows = 150, K = 27;
  const auto feats = at::randn({N, C});
  auto idx = at::randint(0, N, {rows, K}, at::kInt);
  idx.view({-1}).index_put_({at::arange(0, rows * K, 7)}, static_cast<int>(N));
  const auto w = at::randn({K * C, 24}), bias = at::randn({24});
  const auto gathered = at::constant_pad_nd(feats, {0, 0, 0, 1}).index_select(0, idx.view({-1}).to(at::kLong));
  const auto expected = at::addmm(bias, gathered.view({rows, K * C}), w);
  EXPECT_LT(maxAbs(pcl_hfl::model::octreeConv(feats, idx, w, bias), expected), 1e-4);
  // bf16 weights: the products of rows rounded to bf16 stay near the float32 ones.
  const auto bf = pcl_hfl::model::octreeConv(feats, idx, w.to(at::kBFloat16), bias);
  EXPECT_LT(maxAbs(bf, expected) / expected.abs().max().item<double>(), 2e-2);
  EXPECT_THROW(pcl_hfl::model::octreeConv(feats, idx, w.narrow(0, 0, 10).contiguous(), bias), pcl_hfl::InvalidInputError);
  EXPECT_THROW(pcl_hfl::model::linear(x, w2, b2), pcl_hfl::InvalidInputError);
}

// Inference gives OpenBLAS one thread while it runs (its spinning workers took the cores of ours) and gives the
// caller's count back afterwards, also for nested scopes; the kernels take every thread only meanwhile.
TEST(InferenceKernels, OpenBlasHasOneThreadDuringInferenceAndItsCountBackAfter) {
  using GetThreads = int (*)();
  const auto get = reinterpret_cast<GetThreads>(dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
  if (!get) GTEST_SKIP() << "not OpenBLAS";
  pcl_hfl::setNumThreads(2);
  ASSERT_EQ(get(), 2);
  EXPECT_EQ(pcl_hfl::model::kernelThreads(), 1);  // beside OpenBLAS's threads (training's no-grad passes)
  {
    const pcl_hfl::model::InferenceThreadScope outer;
    EXPECT_EQ(get(), 1);
    EXPECT_EQ(pcl_hfl::model::kernelThreads(), 2);
    { const pcl_hfl::model::InferenceThreadScope inner; }
    EXPECT_EQ(get(), 1);
  }
  EXPECT_EQ(get(), 2);
  pcl_hfl::HotFormerLoc model(ModelConfig::fromFile(std::string(PCL_HFL_SOURCE_DIR) + "/share/training/compact.cfg"));
  Octree octree(model.getConfig().octree_depth);
  octree.build({PointMatrix(PointMatrix::Random(500, 3))});
  EXPECT_EQ(model.computeDescriptors(octree).size(), static_cast<std::size_t>(model.getDescriptorSize()));
  EXPECT_EQ(get(), 2);
}
