// SPDX-License-Identifier: BSD-3-Clause
// The inference forward (no LibTorch) against the official code's golden fixtures: every intermediate the fixtures
// hold, the descriptors, the chunked paths, bf16, the weights it loads and writes, and its kernels against plain
// reference loops.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <random>
#include <string>
#include <vector>

#include <dlfcn.h>

#include <gtest/gtest.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/model/hotformerloc.h>
#include <pcl_hfl/model/model_loading.h>
#include <pcl_hfl/threading.h>

#include "parity_support.h"
#include "model/inference_kernels.h"
#include "model/inference_network.h"
#include "model/inference_threads.h"
#include "model/network_structure.h"
#include "model/network_weights.h"
#include "model/state_dict.h"
#include "test_support.h"

namespace {

using pcl_hfl::ModelConfig;
using pcl_hfl::Octree;
using pcl_hfl::PointMatrix;
using pcl_hfl_test::Golden;

using pcl_hfl_test::goldenOctree;
using pcl_hfl_test::kParityFixtures;
using pcl_hfl_test::relativeError;
using Fixture = pcl_hfl_test::ParityFixture;

Fixture loadFixture(const std::string& name) { return pcl_hfl_test::loadParityFixture(name); }
Octree buildOctree(const std::map<std::string, Golden>& golden, int depth) { return goldenOctree(golden, depth); }

pcl_hfl::model::InferenceNetwork networkOf(const Fixture& fx, const std::string& weights = "weights.pth") {
  auto structure = pcl_hfl::model::describeNetwork(fx.cfg);
  auto w = pcl_hfl::model::NetworkWeights::fromStateDict(structure, pcl_hfl::model::readStateDict(fx.dir + "/" + weights));
  return pcl_hfl::model::InferenceNetwork(std::move(structure), std::move(w));
}

class InferenceParity : public pcl_hfl_test::ParityTest {};

TEST_P(InferenceParity, IntermediatesAndDescriptorsMatchOfficial) {
  const Fixture fx = loadFixture(GetParam());
  const auto net = networkOf(fx);
  for (const auto& batch : fx.batches) {
    SCOPED_TRACE(GetParam() + " " + batch);
    const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + batch + ".pt");
    const Octree octree = buildOctree(golden, fx.cfg.octree_depth);
    const pcl_hfl::model::InferenceThreadScope threads;
    pcl_hfl::model::Taps taps;
    const auto desc = net.descriptors(pcl_hfl::model::buildOctreeContext(octree, fx.cfg), &taps);
    pcl_hfl_test::expectTapsMatchGolden(taps, golden, fx.cfg.useAdape(), GetParam() + " " + batch);
    const Golden& g = golden.at("descriptor");
    ASSERT_EQ(desc.size(), g.values.size());
    const double desc_err = pcl_hfl_test::maxAbsDiff(desc.data(), g.values.data(), desc.size());
    EXPECT_LE(desc_err, 2e-7);  // the parity the project holds: float32 rounding of the official arithmetic
    std::printf("[parity] %s %s: descriptor max-abs %.3g\n", GetParam().c_str(), batch.c_str(), desc_err);
  }
}

TEST_P(InferenceParity, StructureListsTheOfficialStateDictInItsOrder) {
  const Fixture fx = loadFixture(GetParam());
  const auto params = pcl_hfl::model::describeNetwork(fx.cfg).parameters();
  const auto official = pcl_hfl::model::readStateDict(fx.dir + "/weights.pth");
  ASSERT_EQ(params.size(), official.size());
  for (std::size_t i = 0; i < params.size(); ++i) {
    EXPECT_EQ(params[i].name, official[i].name) << i;
    EXPECT_EQ(params[i].shape, official[i].array.shape) << params[i].name;
  }
}

TEST_P(InferenceParity, ChunkedAttentionGivesTheSameDescriptors) {
  // Whole layers against one window (dilation block) per product.
  const Fixture fx = loadFixture(GetParam());
  const auto net = networkOf(fx);
  const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + fx.batches.back() + ".pt");
  const auto ctx = pcl_hfl::model::buildOctreeContext(buildOctree(golden, fx.cfg.octree_depth), fx.cfg);
  const pcl_hfl::model::InferenceThreadScope threads;
  pcl_hfl::model::setChunkBytes(std::int64_t(1) << 40);
  const auto whole = net.descriptors(ctx);
  pcl_hfl::model::setChunkBytes(1);
  const auto chunked = net.descriptors(ctx);
  pcl_hfl::model::setChunkBytes(std::int64_t(1) << 20);  // the default
  EXPECT_LT(pcl_hfl_test::maxAbsDiff(whole.data(), chunked.data(), whole.size()), 1e-6);
  EXPECT_LT(pcl_hfl_test::maxAbsDiff(chunked.data(), golden.at("descriptor").values.data(), chunked.size()), 1e-5);
}

TEST_P(InferenceParity, FacadeMatchesAndCheckpointGivesSameWeights) {
  const Fixture fx = loadFixture(GetParam());
  const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_" + fx.batches.back() + ".pt");
  const Octree octree = buildOctree(golden, fx.cfg.octree_depth);
  pcl_hfl::HotFormerLoc from_pth(fx.cfg), from_ckpt(fx.cfg);
  const auto random = from_pth.computeDescriptors(octree);
  from_pth.loadWeights(fx.dir + "/weights.pth");
  from_ckpt.loadWeights(fx.dir + "/weights.ckpt");
  const auto a = from_pth.computeDescriptors(octree);
  EXPECT_EQ(a, from_ckpt.computeDescriptors(octree));
  EXPECT_NE(a, random);
  const Golden& g = golden.at("descriptor");
  ASSERT_EQ(a.size(), g.values.size());
  ASSERT_EQ(from_pth.getDescriptorSize(), g.size(1));
  EXPECT_LE(pcl_hfl_test::maxAbsDiff(a.data(), g.values.data(), a.size()), 2e-7);

  const auto levels = from_pth.computeLocalFeatures(octree);
  ASSERT_EQ(levels.size(), static_cast<std::size_t>(fx.cfg.num_pyramid_levels));
  for (std::size_t j = 0; j < levels.size(); ++j) {
    EXPECT_EQ(levels[j].depth, fx.cfg.getPyramidDepth(static_cast<int>(j)));
    EXPECT_EQ(levels[j].channels, fx.cfg.channels[1]);
    const Golden& last = golden.at("hosa_level" + std::to_string(j) + "_block" +
                                   std::to_string(fx.cfg.num_blocks[1] - 1) + "_out#0");
    ASSERT_EQ(levels[j].features.size(), last.values.size());
    const pcl_hfl::model::Tap mine{last.shape, levels[j].features};
    EXPECT_LT(relativeError(mine, last), 1e-4);
  }
}

TEST_P(InferenceParity, WrittenWeightsReadBackAndAverageOfOneFileIsItself) {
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
  const auto expected = direct.computeDescriptors(octree);
  EXPECT_EQ(drawn.computeDescriptors(octree), expected);
  // What it wrote is the official file's values: loading it gives the same descriptors.
  pcl_hfl::HotFormerLoc reread = pcl_hfl::HotFormerLoc::fromWeights(fx.cfg, tmp.file("direct.pth"));
  EXPECT_EQ(reread.computeDescriptors(octree), expected);
  // The mean of a file with itself (float64 sums) is the file.
  pcl_hfl::HotFormerLoc mean(fx.cfg);
  mean.loadAveragedWeights({weights, fx.dir + "/weights.ckpt"});
  EXPECT_EQ(mean.computeDescriptors(octree), expected);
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

TEST_P(InferenceParity, Bf16DescriptorsAgreeWithFloat32) {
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
      EXPECT_GE(cos, 0.9999) << batch << " cloud " << c;
      std::printf("[bf16] %s %s cloud %zu: cosine to fp32 %.6f\n", GetParam().c_str(), batch.c_str(), c, cos);
    }
  }
}

TEST_P(InferenceParity, OctreeOfAnotherDepthIsRejected) {
  const Fixture fx = loadFixture(GetParam());
  const auto golden = pcl_hfl_test::loadGolden(fx.dir + "/golden_b1.pt");
  const Octree octree = buildOctree(golden, fx.cfg.octree_depth + 1);
  pcl_hfl::HotFormerLoc model(fx.cfg);
  EXPECT_THROW(model.computeDescriptors(octree), pcl_hfl::InvalidInputError);
}

INSTANTIATE_TEST_SUITE_P(Fixtures, InferenceParity, ::testing::Values("tiny-cswp", "tiny-wildplaces", "tiny-oxford"),
                         [](const auto& info) {
                           std::string n = info.param;
                           std::replace(n.begin(), n.end(), '-', '_');
                           return n;
                         });

TEST(Weights, StrictLoadingNamesTheOffendingKey) {
  const ModelConfig cfg = ModelConfig::fromFile(std::string(PCL_HFL_SOURCE_DIR) + "/share/training/compact.cfg");
  const auto structure = pcl_hfl::model::describeNetwork(cfg);
  const auto good = pcl_hfl::model::NetworkWeights::random(structure, 1).toStateDict();
  auto expectError = [&](pcl_hfl::model::ArrayStateDict sd, const std::string& needle) {
    try {
      pcl_hfl::model::NetworkWeights::fromStateDict(structure, std::move(sd));
      ADD_FAILURE() << "accepted: " << needle;
    } catch (const pcl_hfl::ModelError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  auto missing = good;
  missing.erase(missing.begin() + 3);
  expectError(missing, "lacks key '" + good[3].name + "'");
  auto extra = good;
  extra.push_back({"backbone.extra", good[0].array});
  expectError(extra, "unexpected key 'backbone.extra'");
  auto reshaped = good;
  reshaped[5].array.shape.push_back(1);
  reshaped[5].array.strides.push_back(1);
  expectError(reshaped, "'" + good[5].name + "' has shape");
  auto integer = good;
  const std::vector<std::int64_t> ints(static_cast<std::size_t>(good[2].array.numel()), 1);
  integer[2].array = pcl_hfl::io::NdArray::fromBytes(pcl_hfl::io::ScalarType::kInt64, good[2].array.shape, ints.data(),
                                                     ints.size() * sizeof(std::int64_t));
  expectError(integer, "not a floating-point tensor");
  auto repeated = good;
  repeated.push_back(good[0]);
  expectError(repeated, "repeats key");
}

TEST(Weights, RandomWeightsAreSeededAndFollowTheOfficialSchemes) {
  const ModelConfig cfg = ModelConfig::fromFile(std::string(PCL_HFL_SOURCE_DIR) + "/share/training/compact.cfg");
  const auto structure = pcl_hfl::model::describeNetwork(cfg);
  const auto a = pcl_hfl::model::NetworkWeights::random(structure, 7).toStateDict();
  const auto b = pcl_hfl::model::NetworkWeights::random(structure, 7).toStateDict();
  const auto c = pcl_hfl::model::NetworkWeights::random(structure, 8).toStateDict();
  ASSERT_EQ(a.size(), b.size());
  bool differs = false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const auto va = pcl_hfl::model::arrayValues(a[i].array, a[i].name);
    EXPECT_EQ(va, pcl_hfl::model::arrayValues(b[i].array, b[i].name)) << a[i].name;
    differs = differs || va != pcl_hfl::model::arrayValues(c[i].array, c[i].name);
    const std::string& n = a[i].name;
    const double lo = *std::min_element(va.begin(), va.end()), hi = *std::max_element(va.begin(), va.end());
    if (n.find("norm") != std::string::npos && n.size() > 7 && n.compare(n.size() - 7, 7, ".weight") == 0 &&
        a[i].array.shape.size() == 1) {
      EXPECT_EQ(lo, 1.0) << n;  // LayerNorm weights start at one
      EXPECT_EQ(hi, 1.0) << n;
    }
    if (n.find("qkv.weight") != std::string::npos) {  // trunc_normal(0.02)
      double sq = 0;
      for (double v : va) sq += v * v;
      EXPECT_NEAR(std::sqrt(sq / va.size()), 0.02, 0.002) << n;
    }
    if (n.find("patch_embed.convs.0.conv.weights") != std::string::npos)  // Xavier-uniform bound sqrt(6/(27*3+27*c))
      EXPECT_LE(hi, std::sqrt(6.0 / (27.0 * 3 + 27.0 * a[i].array.shape[2])) + 1e-7) << n;
  }
  EXPECT_TRUE(differs);
}

// ---- kernels against plain loops

std::vector<float> randomValues(std::size_t n, float scale, unsigned seed) {
  std::mt19937 engine(seed);
  std::normal_distribution<float> d(0.0f, scale);
  std::vector<float> v(n);
  for (auto& x : v) x = d(engine);
  return v;
}

double referenceGelu(double x) { return 0.5 * x * (1.0 + std::erf(x / std::sqrt(2.0))); }

TEST(InferenceKernels, ProductsMlpAndConvolutionMatchPlainLoops) {
  pcl_hfl::setNumThreads(2);
  const pcl_hfl::model::InferenceThreadScope threads;  // the kernels' row splits over both threads
  ASSERT_EQ(pcl_hfl::model::kernelThreads(), 2);
  const std::int64_t M = 301, C = 48, H = 96, O = 40;
  const auto x = randomValues(M * C, 3.0f, 1);  // GELU sees -15 .. 15
  const auto w1 = randomValues(H * C, 0.2f, 2), b1 = randomValues(H, 1.0f, 3);
  const auto w2 = randomValues(O * H, 0.2f, 4), b2 = randomValues(O, 1.0f, 5);
  const auto skip = randomValues(M * O, 1.0f, 6);
  const pcl_hfl::model::ProductWeights p1{w1.data(), false, true, C, H}, p2{w2.data(), false, true, H, O};
  // reference in double
  std::vector<double> hidden(M * H), ref(M * O);
  for (std::int64_t r = 0; r < M; ++r) {
    for (std::int64_t j = 0; j < H; ++j) {
      double a = b1[j];
      for (std::int64_t k = 0; k < C; ++k) a += double(x[r * C + k]) * w1[j * C + k];
      hidden[r * H + j] = a;
    }
    for (std::int64_t j = 0; j < O; ++j) {
      double a = b2[j];
      for (std::int64_t k = 0; k < H; ++k) a += referenceGelu(hidden[r * H + k]) * w2[j * H + k];
      ref[r * O + j] = a;
    }
  }
  std::vector<float> lin(M * H);
  pcl_hfl::model::linearInto(x.data(), C, M, p1, b1.data(), lin.data(), H);
  EXPECT_LT(pcl_hfl_test::maxAbsDiff(lin.data(), hidden.data(), lin.size()), 1e-4);
  std::vector<float> out(skip);
  pcl_hfl::model::mlpInto(x.data(), M, p1, b1.data(), p2, b2.data(), out.data(), /*accumulate=*/true);
  double worst = 0;
  for (std::size_t i = 0; i < out.size(); ++i) worst = std::max(worst, std::abs(out[i] - (ref[i] + skip[i])));
  EXPECT_LT(worst, 1e-3);
  // GELU over its whole range, to about float32 rounding.
  std::vector<float> g(4801);
  for (std::size_t i = 0; i < g.size(); ++i) g[i] = static_cast<float>(-12.0 + 24.0 * i / 4800.0);
  std::vector<float> gelu(g);
  pcl_hfl::model::gelu(gelu.data(), static_cast<std::int64_t>(gelu.size()));
  for (std::size_t i = 0; i < g.size(); ++i)
    ASSERT_LT(std::abs(gelu[i] - referenceGelu(g[i])) / std::max(1.0, std::abs(double(g[i]))), 2e-7) << g[i];

  // ocnn's convolution: 27 neighbours per row, every 7th missing (any index outside the rows).
  const std::int64_t N = 200, CI = 8, rows = 150, K = 27, CO = 24;
  const auto feats = randomValues(N * CI, 1.0f, 7), w = randomValues(K * CI * CO, 1.0f, 8), bias = randomValues(CO, 1.0f, 9);
  std::mt19937 engine(10);
  std::vector<std::int32_t> idx(rows * K);
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i % 7 == 0 ? static_cast<std::int32_t>(N) : static_cast<std::int32_t>(engine() % N);
  std::vector<double> expected(rows * CO);
  for (std::int64_t r = 0; r < rows; ++r)
    for (std::int64_t o = 0; o < CO; ++o) {
      double a = bias[o];
      for (std::int64_t k = 0; k < K; ++k) {
        const std::int32_t src = idx[r * K + k];
        if (src >= N) continue;
        for (std::int64_t c = 0; c < CI; ++c) a += double(feats[src * CI + c]) * w[(k * CI + c) * CO + o];
      }
      expected[r * CO + o] = a;
    }
  const pcl_hfl::model::ProductWeights pw{w.data(), false, false, K * CI, CO};
  std::vector<float> conv(rows * CO);
  pcl_hfl::model::octreeConv(feats.data(), N, CI, idx.data(), rows, K, pw, bias.data(), conv.data());
  EXPECT_LT(pcl_hfl_test::maxAbsDiff(conv.data(), expected.data(), conv.size()), 1e-4);
  // bf16 weights: the products of rows rounded to bf16 stay near the float32 ones.
  if (pcl_hfl::cpuHasBf16()) {
    std::vector<std::uint16_t> wb(w.size());
    pcl_hfl::model::toBf16(w.data(), static_cast<std::int64_t>(w.size()), wb.data());
    const pcl_hfl::model::ProductWeights pb{wb.data(), true, false, K * CI, CO};
    std::vector<float> bf(rows * CO);
    pcl_hfl::model::octreeConv(feats.data(), N, CI, idx.data(), rows, K, pb, bias.data(), bf.data());
    double scale = 0;
    for (double v : expected) scale = std::max(scale, std::abs(v));
    EXPECT_LT(pcl_hfl_test::maxAbsDiff(bf.data(), expected.data(), bf.size()) / scale, 2e-2);
  }
  EXPECT_THROW(pcl_hfl::model::octreeConv(feats.data(), N, CI, idx.data(), rows, K,
                                          pcl_hfl::model::ProductWeights{w.data(), false, false, 10, CO}, bias.data(),
                                          conv.data()),
               pcl_hfl::InvalidInputError);
}

TEST(InferenceKernels, WindowAttentionMatchesPlainSoftmax) {
  const std::int64_t W = 5, T = 9, C = 16;
  const int heads = 2;
  const std::int64_t d = C / heads;
  const auto qkv = randomValues(W * T * 3 * C, 1.0f, 11);
  std::vector<float> masks(T * T, 0.0f);
  for (std::int64_t i = 0; i < T; ++i)
    for (std::int64_t j = 0; j < T; ++j) masks[i * T + j] = (i < 4) == (j < 4) ? 0.0f : -1000.0f;
  const std::vector<std::int64_t> mask_of = {-1, 0, -1, -1, 0};
  const float scale = 1.0f / std::sqrt(static_cast<float>(d));
  std::vector<float> out(W * T * C);
  pcl_hfl::model::windowAttention(qkv.data(), W, T, C, heads, scale, nullptr, masks.data(), mask_of, out.data());
  double worst = 0;
  for (std::int64_t w = 0; w < W; ++w)
    for (std::int64_t h = 0; h < heads; ++h)
      for (std::int64_t i = 0; i < T; ++i) {
        std::vector<double> s(T);
        double m = -1e300, sum = 0;
        for (std::int64_t j = 0; j < T; ++j) {
          double a = 0;
          for (std::int64_t c = 0; c < d; ++c)
            a += double(qkv[(w * T + i) * 3 * C + h * d + c]) * scale * qkv[(w * T + j) * 3 * C + C + h * d + c];
          if (mask_of[w] >= 0) a += masks[i * T + j];
          s[j] = a;
          m = std::max(m, a);
        }
        for (auto& v : s) sum += (v = std::exp(v - m));
        for (std::int64_t c = 0; c < d; ++c) {
          double o = 0;
          for (std::int64_t j = 0; j < T; ++j) o += s[j] / sum * qkv[(w * T + j) * 3 * C + 2 * C + h * d + c];
          worst = std::max(worst, std::abs(o - out[(w * T + i) * C + h * d + c]));
        }
      }
  EXPECT_LT(worst, 1e-5);
}

// Inference gives OpenBLAS one thread while it runs (its spinning workers took the cores of ours) and gives the
// caller's count back afterwards, also for nested scopes; the kernels take every thread only meanwhile.
TEST(InferenceKernels, OpenBlasHasOneThreadDuringInferenceAndItsCountBackAfter) {
  if (pcl_hfl::blasDescription().rfind("OpenBLAS", 0) != 0) GTEST_SKIP() << "not OpenBLAS";  // loads the BLAS
  using GetThreads = int (*)();
  const auto get = reinterpret_cast<GetThreads>(dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
  ASSERT_NE(get, nullptr);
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
  pcl_hfl::HotFormerLoc model(ModelConfig::fromFile(std::string(PCL_HFL_SOURCE_DIR) + "/share/training/compact.cfg"));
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
  PCL_HFL_REQUIRE_SHARED(kParityFixtures + "/tiny-cswp/weights.pth");
  const pcl_hfl_test::Fixture f = pcl_hfl_test::loadFixture("tiny-cswp");
  pcl_hfl::ModelSource source;
  source.config_path = f.dir + "/model.cfg";
  source.weights_path = f.dir + "/weights.pth";
  source.octree_depth = f.octree_depth;
  source.normalize_points = f.normalize_points;
  EXPECT_EQ(pcl_hfl::modelIdentity(source).weights_hash.rfind("xxh3-64:", 0), 0u);
}

}  // namespace
