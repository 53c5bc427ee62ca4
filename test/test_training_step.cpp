// SPDX-License-Identifier: BSD-3-Clause
// Multistaged backpropagation (spec §5.2) against single-pass backpropagation, and the trainer end to end on tiny
// synthetic clouds: checkpoints in the official layout loaded back by the inference model, resume, errors.
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <random>
#include <string>
#include <unistd.h>

#include <gtest/gtest.h>

#include "test_support.h"
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>
#include <ATen/CPUGeneratorImpl.h>
#include <torch/utils.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/filters/preprocessing.h>
#include <pcl_hfl/model/hotformerloc.h>
#include <pcl_hfl/threading.h>
#include <pcl_hfl/training/trainer.h>

#include "training/checkpoint.h"
#include "training/gather.h"
#include "io/torch_archive.h"
#include "training/losses.h"
#include "training/training_step.h"

using namespace pcl_hfl;
using namespace pcl_hfl::training;
using namespace pcl_hfl::datasets;

namespace {

ModelConfig compactConfig() { return ModelConfig::fromFile(std::string(PCL_HFL_SOURCE_DIR) + "/share/training/compact.cfg"); }

/** A synthetic world of pillars; the cloud at x sees those within 25 m, in its own frame. */
PointMatrix sceneAt(double x, std::uint64_t noise_seed) {
  std::mt19937_64 world(1234);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Eigen::Vector3d> pts;
  for (int p = 0; p < 120; ++p) {
    const double px = -40.0 + 240.0 * u(world), py = -25.0 + 50.0 * u(world), h = 1.0 + 6.0 * u(world);
    for (int k = 0; k < 12; ++k) pts.emplace_back(px + 0.5 * u(world), py + 0.5 * u(world), h * k / 12.0);
  }
  std::mt19937_64 rng(noise_seed);
  std::normal_distribution<double> n(0.0, 0.02);
  std::vector<Eigen::Vector3f> local;
  for (const auto& q : pts)
    if (std::hypot(q.x() - x, q.y()) < 25.0) local.emplace_back(q.x() - x + n(rng), q.y() + n(rng), q.z() + n(rng));
  PointMatrix m(static_cast<Eigen::Index>(local.size()), 3);
  for (std::size_t i = 0; i < local.size(); ++i) m.row(static_cast<Eigen::Index>(i)) = local[i].transpose();
  return m;
}

using pcl_hfl_test::TempDir;

/** 24 clouds every 5 m along the world's x axis; the last 8 are the validation stretch. */
DatasetManifest syntheticDataset(const std::string& dir) {
  DatasetManifest m;
  for (int i = 0; i < 24; ++i) {
    const auto pts = sceneAt(5.0 * i, static_cast<std::uint64_t>(i));
    pcl::PointCloud<pcl::PointXYZ> c;
    for (Eigen::Index r = 0; r < pts.rows(); ++r) c.push_back(pcl::PointXYZ(pts(r, 0), pts(r, 1), pts(r, 2)));
    const std::string file = dir + "/c" + std::to_string(i) + ".pcd";
    pcl::io::savePCDFileBinary(file, c);
    ManifestEntry e;
    e.file = file;
    e.x = 5.0 * i;
    e.split = i >= 16 ? "val" : "train";
    m.entries.push_back(e);
  }
  return m;
}

TrainerOptions tinyOptions(const std::string& out) {
  TrainerOptions o;
  o.model = compactConfig();
  o.output_dir = out;
  o.epochs = 2;
  o.batch_size = 8;
  o.batch_split_size = 4;
  o.schedule.base_lr = 1e-3;
  o.schedule.warmup_epochs = 1;
  o.tuples.positive_distance = 7.0;
  o.tuples.negative_distance = 20.0;
  o.eval_distance = 7.0;
  o.val_every = 1;
  o.save_every = 1;
  return o;
}

/** One epoch, no validation. */
TrainerOptions oneEpochOptions(const std::string& out) {
  auto o = tinyOptions(out);
  o.epochs = 1;
  o.val_every = 0;
  return o;
}

}  // namespace

TEST(TrainingTool, TrainsWithACropAndRejectsBadOptions) {
  const std::string tool = std::string(PCL_HFL_BINARY_DIR) + "/pcl_hfl_train";
  if (!pcl_hfl_test::pathExists(tool)) GTEST_SKIP() << tool << " is not built";
  const TempDir scratch;
  syntheticDataset(scratch.path()).writeCsv(scratch / "manifest.csv");
  const std::string common = tool + " --model-config " + std::string(PCL_HFL_SOURCE_DIR) +
                             "/share/training/compact.cfg --manifest " + (scratch / "manifest.csv") +
                             " --epochs 1 --batch-size 8 --batch-split-size 4 --warmup-epochs 1 --pos-dist 7 "
                             "--neg-dist 20 --eval-dist 7 --val-every 1 --threads 2 --quiet";
  int rc = -1;
  const std::string out =
      pcl_hfl_test::runCommand(common + " --crop-radius 22 --output-dir " + (scratch / "run") + " 2>&1", &rc);
  ASSERT_EQ(rc, 0) << out;
  const auto top = io::loadTorchArchive(scratch / "run/final.ckpt");
  EXPECT_DOUBLE_EQ(top.toDict().find("pcl_hfl_crop_radius")->toDouble(), 22.0);
  EXPECT_EQ(top.toDict().find("pcl_hfl_yaw_alignment")->toString(), "none");
  // --precision bf16 reaches the trainer: the same run with bf16 products has another, nearby epoch-1 loss (the
  // emulation switch lets it run on CPUs without AVX512_BF16, where it is refused otherwise).
  const std::string bf16_out = pcl_hfl_test::runCommand(
      "PCL_HFL_BF16_EMULATION=1 " + common + " --crop-radius 22 --precision bf16 --output-dir " + (scratch / "bf16") +
          " 2>&1",
      &rc);
  ASSERT_EQ(rc, 0) << bf16_out;
  auto epochOneLoss = [](const std::string& log) {
    std::ifstream in(log);
    std::string line;
    while (std::getline(in, line))
      if (line.rfind("1,", 0) == 0) return std::stod(line.substr(line.find(',', 2) + 1));
    return std::nan("");
  };
  const double loss32 = epochOneLoss(scratch / "run/training_log.csv");
  const double loss16 = epochOneLoss(scratch / "bf16/training_log.csv");
  ASSERT_TRUE(std::isfinite(loss32) && std::isfinite(loss16));
  EXPECT_NE(loss16, loss32);
  EXPECT_NEAR(loss16, loss32, 0.05);
  pcl_hfl_test::runCommand(common + " --precision fp16 --output-dir " + (scratch / "bad") + " 2>&1", &rc);
  EXPECT_EQ(rc, 2);
  pcl_hfl_test::runCommand(common + " --crop-radius -1 --output-dir " + (scratch / "bad") + " 2>&1", &rc);
  EXPECT_EQ(rc, 2);
  pcl_hfl_test::runCommand(common + " --output-dir " + (scratch / "none") + " --manifest-typo x 2>&1", &rc);
  EXPECT_EQ(rc, 2);
  EXPECT_FALSE(pcl_hfl_test::pathExists(scratch / "bad/final.ckpt"));
}

TEST(TrainingTool, AveragesTheWeightsOfCheckpoints) {
  const std::string tool = std::string(PCL_HFL_BINARY_DIR) + "/pcl_hfl_train";
  if (!pcl_hfl_test::pathExists(tool)) GTEST_SKIP() << tool << " is not built";
  const TempDir scratch;
  HotFormerLoc(compactConfig(), 1).saveWeights(scratch / "a.pth");
  HotFormerLoc(compactConfig(), 2).saveWeights(scratch / "b.pth");
  const std::string avg = tool + " --model-config " + std::string(PCL_HFL_SOURCE_DIR) + "/share/training/compact.cfg";
  int rc = -1;
  std::string out = pcl_hfl_test::runCommand(
      avg + " --average " + (scratch / "a.pth") + " " + (scratch / "b.pth") + " --output-weights " +
          (scratch / "mean.pth") + " 2>&1", &rc);
  ASSERT_EQ(rc, 0) << out;
  const auto a = model::loadStateDict(scratch / "a.pth"), b = model::loadStateDict(scratch / "b.pth");
  const auto mean = model::loadStateDict(scratch / "mean.pth");
  ASSERT_EQ(mean.size(), a.size());
  int differing = 0;
  for (std::size_t i = 0; i < mean.size(); ++i) {
    ASSERT_EQ(mean[i].name, a[i].name);
    EXPECT_TRUE(mean[i].tensor.allclose((a[i].tensor + b[i].tensor) / 2, 1e-6, 1e-7)) << mean[i].name;
    differing += !a[i].tensor.equal(b[i].tensor);
  }
  EXPECT_GT(differing, 10);  // the two seeds gave different weights: the mean is not one of them
  // The averaged file is a model the tools load; a file of another network is refused and nothing is written.
  EXPECT_NO_THROW(HotFormerLoc::fromWeights(compactConfig(), scratch / "mean.pth"));
  out = pcl_hfl_test::runCommand(tool + " --preset cs-wild-places --average " + (scratch / "a.pth") +
                                     " --output-weights " + (scratch / "bad.pth") + " 2>&1", &rc);
  EXPECT_EQ(rc, 1) << out;
  EXPECT_FALSE(pcl_hfl_test::pathExists(scratch / "bad.pth"));
  pcl_hfl_test::runCommand(avg + " --average " + (scratch / "a.pth") + " 2>&1", &rc);
  EXPECT_EQ(rc, 2);  // no --output-weights
}

/** Six scenes in three sub-batches of two, each pair positives of each other, and its TruncatedSmoothAP. */
struct PairedBatch {
  std::vector<std::vector<PointMatrix>> chunks = std::vector<std::vector<PointMatrix>>(3);
  at::Tensor pos = at::zeros({6, 6}, at::kBool), neg = at::ones({6, 6}, at::kBool);
  BatchLoss loss;
  PairedBatch() {
    for (int i = 0; i < 6; ++i) chunks[i / 2].push_back(preparePoints(sceneAt(4.0 * i, i), PreprocessingOptions()));
    for (int i = 0; i < 6; ++i) {
      neg[i][i] = false;
      if (i % 2 == 0) {
        pos[i][i + 1] = pos[i + 1][i] = true;
        neg[i][i + 1] = neg[i + 1][i] = false;
      }
    }
    SmoothApOptions ap;
    ap.tau = 0.1;
    loss = [p = pos, n = neg, ap](const at::Tensor& e) { return truncatedSmoothAp(e, p, n, ap); };
  }
};

/** The gradients of \p net's parameters (cloned), which are then cleared. */
std::vector<at::Tensor> takeGradients(model::HotFormerLocNetImpl& net) {
  std::vector<at::Tensor> g;
  for (auto& p : net.parameters()) {
    EXPECT_TRUE(p.grad().defined());
    g.push_back(p.grad().defined() ? p.grad().clone() : at::zeros_like(p));
    p.mutable_grad() = at::Tensor();
  }
  return g;
}

TEST(TrainingStep, MultistagedGradientsEqualSinglePassBackpropagation) {
  setNumThreads(2);
  model::HotFormerLocNet net(compactConfig());
  net->initialise(3);
  net->train();
  const PairedBatch batch;
  const auto& chunks = batch.chunks;
  const auto& loss = batch.loss;
  const at::Device cpu(at::kCPU);
  // Stage 1 on the inference network (what the trainer runs on the CPU) against stage 1 on LibTorch.
  const auto fast = multistagedBackward(*net, chunks, loss, cpu, true);
  const auto g_fast = takeGradients(*net);
  const auto multi = multistagedBackward(*net, chunks, loss, cpu, false);
  const auto g1 = takeGradients(*net);
  EXPECT_NEAR(fast.loss, multi.loss, 1e-5);
  const double stage1_error = (fast.embeddings - multi.embeddings).abs().max().item<double>();
  EXPECT_LT(stage1_error, 1e-5);
  EXPECT_GT(stage1_error, 0.0);  // another implementation's float sums: the inference network did run
  double fast_worst = 0.0, fast_largest = 0.0;
  for (std::size_t i = 0; i < g1.size(); ++i) {
    fast_largest = std::max(fast_largest, g1[i].abs().max().item<double>());
    fast_worst = std::max(fast_worst, (g_fast[i] - g1[i]).abs().max().item<double>());
  }
  EXPECT_LT(fast_worst, 1e-4 * fast_largest);
  const auto single = singlePassBackward(*net, chunks, loss, cpu);
  // Float32 sums in another order: a loss near 0.6 has an ulp of 6e-8 (the sanitizer build, -O2, differed by 2).
  EXPECT_NEAR(multi.loss, single.loss, 1e-6);
  EXPECT_LT((multi.embeddings - single.embeddings).abs().max().item<double>(), 1e-6);
  double largest = 0.0, worst = 0.0;
  const auto params = net->parameters();
  for (std::size_t i = 0; i < params.size(); ++i) {
    largest = std::max(largest, g1[i].abs().max().item<double>());
    worst = std::max(worst, (g1[i] - params[i].grad()).abs().max().item<double>());
  }
  EXPECT_GT(largest, 1e-4);  // a real gradient reached the parameters
  EXPECT_LT(worst, 1e-5);
}

// --precision bf16 for training: the same step with the products of stages 1 and 3 in bf16 lands near the float32
// step (bf16 keeps 8 bits of mantissa: ~0.4 % per product), and does differ from it (the bf16 paths ran).
TEST(TrainingStep, Bf16ProductsGiveAStepNearTheFloat32One) {
  setNumThreads(2);
  model::HotFormerLocNet net(compactConfig());
  net->initialise(3);
  net->train();
  const PairedBatch batch;
  const at::Device cpu(at::kCPU);
  const auto f32 = multistagedBackward(*net, batch.chunks, batch.loss, cpu, true);
  const auto g32 = takeGradients(*net);
  net->setProductPrecision(Precision::kBFloat16);
  EXPECT_EQ(net->productPrecision(), Precision::kBFloat16);
  const auto b16 = multistagedBackward(*net, batch.chunks, batch.loss, cpu, true);
  const auto g16 = takeGradients(*net);
  net->setProductPrecision(Precision::kFloat32);
  const auto again = multistagedBackward(*net, batch.chunks, batch.loss, cpu, true);
  const auto g32_again = takeGradients(*net);
  EXPECT_EQ(again.loss, f32.loss);  // switching back restores the float32 arithmetic exactly
  EXPECT_TRUE(at::equal(g32_again[0], g32[0]));

  const double embedding_error = (b16.embeddings - f32.embeddings).abs().max().item<double>();
  EXPECT_GT(embedding_error, 1e-5);  // far above float32 reordering: the bf16 products ran
  EXPECT_LT(embedding_error, 0.05);  // unit descriptors
  EXPECT_NEAR(b16.loss, f32.loss, 0.02);
  // The update direction: the whole gradient's cosine to float32's.
  double dot = 0.0, n32 = 0.0, n16 = 0.0;
  for (std::size_t i = 0; i < g32.size(); ++i) {
    dot += (g32[i] * g16[i]).sum().item<double>();
    n32 += g32[i].square().sum().item<double>();
    n16 += g16[i].square().sum().item<double>();
  }
  ASSERT_GT(n32, 1e-12);
  std::printf("[bf16] embeddings max-abs %.2e, loss %.6f vs %.6f, gradient cosine %.6f\n", embedding_error, b16.loss,
              f32.loss, dot / std::sqrt(n32 * n16));
  EXPECT_GT(dot / std::sqrt(n32 * n16), 0.98);
  EXPECT_LT(dot / std::sqrt(n32 * n16), 1.0 - 1e-9);
}

TEST(TrainingStep, GradientCheckpointingGivesTheSameGradientsWithStochasticDepth) {
  setNumThreads(2);
  std::vector<std::vector<PointMatrix>> chunks(1);
  for (int i = 0; i < 4; ++i) chunks[0].push_back(preparePoints(sceneAt(5.0 * i, i), PreprocessingOptions()));
  auto pos = at::zeros({4, 4}, at::kBool), neg = at::ones({4, 4}, at::kBool);
  for (int i = 0; i < 4; ++i) neg[i][i] = false;
  pos[0][1] = pos[1][0] = pos[2][3] = pos[3][2] = true;
  neg[0][1] = neg[1][0] = neg[2][3] = neg[3][2] = false;
  SmoothApOptions ap;
  ap.tau = 0.1;
  const BatchLoss loss = [&](const at::Tensor& e) { return truncatedSmoothAp(e, pos, neg, ap); };
  std::vector<std::vector<at::Tensor>> grads;
  std::vector<double> losses;
  for (bool recompute : {false, true}) {
    auto cfg = compactConfig();
    cfg.grad_checkpoint = recompute;
    cfg.drop_path = 0.3;  // the recomputation must redraw the same masks
    model::HotFormerLocNet net(cfg);
    net->initialise(3);
    net->train();
    net->enableStochasticDepth(true);
    at::manual_seed(11);
    losses.push_back(singlePassBackward(*net, chunks, loss, at::Device(at::kCPU)).loss);
    grads.emplace_back();
    for (auto& p : net->parameters()) {
      ASSERT_TRUE(p.grad().defined());
      grads.back().push_back(p.grad().clone());
    }
  }
  EXPECT_NEAR(losses[0], losses[1], 1e-7);
  double largest = 0.0, worst = 0.0;
  for (std::size_t i = 0; i < grads[0].size(); ++i) {
    largest = std::max(largest, grads[0][i].abs().max().item<double>());
    worst = std::max(worst, (grads[0][i] - grads[1][i]).abs().max().item<double>());
  }
  EXPECT_GT(largest, 1e-4);
  // Float rounding, not bitwise: the checkpointed forward runs without autograd, i.e. through the fused inference
  // kernels, whose sums run in another order than LibTorch's ops (seen: 1.1e-6 on gradients up to 0.69). A redrawn
  // stochastic-depth mask would differ by orders of magnitude more.
  EXPECT_LT(worst, 1e-5 * largest);
}

// The CPU gathers of the training network against LibTorch's ops: the same forward, bitwise the same gradient for
// the row gather (its scatter adds in index_add_'s order); the convolutions and LayerNorm up to float rounding.
TEST(TrainingStep, GathersMatchLibTorchsOpsAndTheirGradients) {
  auto gen = at::detail::createCPUGenerator(5);
  const auto x = at::randn({50, 8}, gen, at::kFloat).requires_grad_(true);
  const auto idx = at::randint(0, 51, {300}, gen, at::kInt);  // 50: the zero row
  const auto g = at::randn({300, 8}, gen, at::kFloat);
  const auto ours = model::gatherRows(x, idx);
  ours.backward(g);
  const auto ours_grad = x.grad().clone();
  x.grad().zero_();
  const auto ref = at::constant_pad_nd(x, {0, 0, 0, 1}).index_select(0, idx);
  ref.backward(g);
  EXPECT_TRUE(at::equal(ours, ref));
  EXPECT_TRUE(at::equal(ours_grad, x.grad()));
  EXPECT_GT(ours_grad.abs().max().item<double>(), 0.1);
  EXPECT_THROW(model::gatherRows(x, at::full({1}, 51, at::kLong)), c10::Error);

  // Octree convolution (2 row chunks, with a bias) against the gather + addmm form.
  {
    const auto cw = at::randn({4 * 8, 5}, gen, at::kFloat).requires_grad_(true);
    const auto cb = at::randn({5}, gen, at::kFloat).requires_grad_(true);
    const auto cidx = at::randint(0, 51, {40, 4}, gen, at::kInt);
    const auto cg = at::randn({40, 5}, gen, at::kFloat);
    x.grad().zero_();
    const auto out = model::octreeConvolution(x, cidx, cw, cb, 25);
    out.backward(cg);
    const auto dx = x.grad().clone(), dw = cw.grad().clone(), db = cb.grad().clone();
    x.grad().zero_();
    cw.grad().zero_();
    cb.grad().zero_();
    const auto ref = at::addmm(cb, at::constant_pad_nd(x, {0, 0, 0, 1}).index_select(0, cidx.reshape({-1})).view({40, -1}), cw);
    ref.backward(cg);
    EXPECT_LT((out - ref).abs().max().item<double>(), 1e-5);
    EXPECT_LT((dx - x.grad()).abs().max().item<double>(), 1e-5);
    EXPECT_LT((dw - cw.grad()).abs().max().item<double>(), 1e-4);
    EXPECT_TRUE(at::equal(db, cb.grad()));
    EXPECT_GT(dw.abs().max().item<double>(), 1.0);
  }

  // Linear layers by oneDNN (3-D rows, with and without a bias) against at::linear; in bf16 within bf16's rounding.
  for (bool bf16 : {false, true}) {
    for (bool with_bias : {false, true}) {
      const auto lx = at::randn({3, 70, 24}, gen, at::kFloat).requires_grad_(true);
      const auto lw = at::randn({40, 24}, gen, at::kFloat).requires_grad_(true);
      const auto lb = at::randn({40}, gen, at::kFloat).requires_grad_(true);
      const auto lg = at::randn({3, 70, 40}, gen, at::kFloat);
      const auto out = model::linearProduct(lx, lw, with_bias ? lb : at::Tensor(), bf16);
      out.backward(lg);
      const auto dx = lx.grad().clone(), dw = lw.grad().clone();
      const auto db = with_bias ? lb.grad().clone() : at::Tensor();
      lx.grad().zero_();
      lw.grad().zero_();
      if (with_bias) lb.grad().zero_();
      const auto ref = at::linear(lx, lw, with_bias ? lb : at::Tensor());
      ref.backward(lg);
      // Relative to each result's largest value: float32 rounding, or bf16's 8-bit mantissa (~0.4 % per operand).
      auto rel = [](const at::Tensor& a, const at::Tensor& b) {
        return ((a - b).abs().max() / b.abs().max()).item<double>();
      };
      const double bound = bf16 ? 2e-2 : 1e-6;
      EXPECT_LT(rel(out, ref), bound) << bf16;
      EXPECT_LT(rel(dx, lx.grad()), bound) << bf16;
      EXPECT_LT(rel(dw, lw.grad()), bound) << bf16;
      if (bf16) EXPECT_GT(rel(out, ref), 1e-5);  // the operands were rounded
      EXPECT_EQ(out.sizes(), ref.sizes());
      if (with_bias) EXPECT_TRUE(at::allclose(db, lb.grad()));
    }
  }

  // LayerNorm with and without a skip, rows of 2-D and 3-D inputs, against at::layer_norm.
  for (bool with_skip : {false, true}) {
    const auto lx = at::randn({3, 70, 16}, gen, at::kFloat).mul_(3.0).add_(1.0).requires_grad_(true);
    const auto lw = at::randn({16}, gen, at::kFloat).requires_grad_(true);
    const auto lb = at::randn({16}, gen, at::kFloat).requires_grad_(true);
    const auto skip = at::randn({3, 70, 16}, gen, at::kFloat).requires_grad_(true);
    const auto lg = at::randn({3, 70, 16}, gen, at::kFloat);
    const auto out = model::layerNormalization(lx, lw, lb, with_skip ? skip : at::Tensor(), 1e-5);
    out.backward(lg);
    const auto dx = lx.grad().clone(), dw = lw.grad().clone(), db = lb.grad().clone();
    const auto ds = with_skip ? skip.grad().clone() : at::Tensor();
    lx.grad().zero_();
    lw.grad().zero_();
    lb.grad().zero_();
    auto ref = at::layer_norm(lx, {16}, lw, lb, 1e-5);
    if (with_skip) {
      skip.grad().zero_();
      ref = ref + skip;
    }
    ref.backward(lg);
    EXPECT_LT((out - ref).abs().max().item<double>(), 1e-5) << with_skip;
    EXPECT_LT((dx - lx.grad()).abs().max().item<double>(), 1e-5) << with_skip;
    EXPECT_LT((dw - lw.grad()).abs().max().item<double>(), 1e-4) << with_skip;
    EXPECT_LT((db - lb.grad()).abs().max().item<double>(), 1e-4) << with_skip;
    EXPECT_GT(dw.abs().max().item<double>(), 1.0);
    EXPECT_GT(dx.abs().max().item<double>(), 0.1);
    if (with_skip) EXPECT_TRUE(at::equal(ds, skip.grad()));
  }
  EXPECT_THROW(model::layerNormalization(x, at::ones({7}), at::zeros({7}), at::Tensor(), 1e-5), c10::Error);

  // Depth-wise convolution against the slot-by-slot LibTorch form.
  const auto w = at::randn({27, 8}, gen, at::kFloat).requires_grad_(true);
  const auto nb = at::randint(0, 51, {50, 27}, gen, at::kInt);
  x.grad().zero_();
  const auto dw_out = model::depthwiseConvolution(x, nb, w);
  dw_out.backward(g.narrow(0, 0, 50));
  const auto dw_dx = x.grad().clone(), dw_dw = w.grad().clone();
  x.grad().zero_();
  w.grad().zero_();
  const auto xz = at::constant_pad_nd(x, {0, 0, 0, 1});
  auto dw_ref = xz.index_select(0, nb.select(1, 0)) * w[0];
  for (int k = 1; k < 27; ++k) dw_ref = dw_ref + xz.index_select(0, nb.select(1, k)) * w[k];
  dw_ref.backward(g.narrow(0, 0, 50));
  EXPECT_LT((dw_out - dw_ref).abs().max().item<double>(), 1e-5);
  EXPECT_LT((dw_dx - x.grad()).abs().max().item<double>(), 1e-5);
  EXPECT_LT((dw_dw - w.grad()).abs().max().item<double>(), 1e-4);
  EXPECT_GT(dw_dw.abs().max().item<double>(), 1.0);

}

// The fused window attention (inference forward, own backward) against LibTorch's ops on the official formula:
// softmax((scale q) k^T + bias + mask) v with the three-row bias lookup, without and with relay tokens, some
// windows masked; forward, dL/dqkv and dL/dtable up to float rounding.
TEST(TrainingStep, WindowAttentionMatchesLibTorchsOpsAndTheirGradients) {
  auto gen = at::detail::createCPUGenerator(6);
  const std::int64_t bound = 3, R = 2 * bound + 1, W = 5, T = 17, H = 2, C = 16, d = C / H;
  const double scale = 1.0 / std::sqrt(static_cast<double>(d));
  for (bool relay : {false, true}) {
    const auto qkv = at::randn({W, T, 3 * C}, gen, at::kFloat).mul_(2.0).requires_grad_(true);
    const auto table = at::randn({3 * R, H}, gen, at::kFloat).requires_grad_(true);
    const auto xyz = at::randint(-5, 6, {W, T, 3}, gen, at::kLong);
    auto masks = at::zeros({2, 1, T, T}, at::kFloat);
    masks.narrow(3, 0, 5).fill_(-1000.0f);                    // mask 0 hides keys 0-4
    masks.select(0, 1).narrow(2, 3, 2).fill_(-1000.0f);       // mask 1 hides keys 3 and 4
    const std::vector<std::int64_t> mask_of = {-1, 0, -1, 1, -1};
    const auto g = at::randn({W, T, C}, gen, at::kFloat);
    const auto ours = model::octreeWindowAttention(qkv, H, scale, table, xyz, bound, relay, masks, mask_of);
    ours.backward(g);
    const auto dqkv = qkv.grad().clone(), dtable = table.grad().clone();
    qkv.grad().zero_();
    table.grad().zero_();

    const auto rows = (xyz.unsqueeze(2) - xyz.unsqueeze(1)).clamp(-bound, bound) + bound + at::arange(3, at::kLong) * R;
    auto bias = table.index_select(0, rows.reshape({-1})).view({W, T, T, 3, H}).sum(3).permute({0, 3, 1, 2});
    if (relay) {
      auto keep = at::ones({T, T}, at::kFloat);
      keep.select(0, 0).zero_();
      keep.select(1, 0).zero_();
      bias = bias * keep;
    }
    auto window_mask = at::zeros({W, 1, T, T}, at::kFloat);
    window_mask[1].copy_(masks[0]);
    window_mask[3].copy_(masks[1]);
    const auto parts = qkv.view({W, T, 3, H, d}).permute({2, 0, 3, 1, 4});
    const auto attn = at::softmax(at::matmul(parts[0] * scale, parts[1].transpose(-2, -1)) + bias + window_mask, -1);
    const auto ref = at::matmul(attn, parts[2]).transpose(1, 2).reshape({W, T, C});
    ref.backward(g);
    EXPECT_LT((ours - ref).abs().max().item<double>(), 1e-5) << relay;
    EXPECT_LT((dqkv - qkv.grad()).abs().max().item<double>(), 1e-4) << relay;
    EXPECT_LT((dtable - table.grad()).abs().max().item<double>(), 1e-4) << relay;
    EXPECT_GT(dqkv.abs().max().item<double>(), 0.1);
    EXPECT_GT(dtable.abs().max().item<double>(), 0.1);
    // The masked keys get (almost) no gradient through the attention.
    EXPECT_LT(dqkv[1].narrow(0, 0, 5).narrow(1, C, C).abs().max().item<double>(), 1e-6) << relay;
  }
  const auto qkv = at::randn({W, T, 3 * C}, gen, at::kFloat);
  const auto table = at::randn({3 * R, H}, gen, at::kFloat);
  const auto xyz = at::randint(-5, 6, {W, T, 3}, gen, at::kLong);
  EXPECT_THROW(model::octreeWindowAttention(qkv, H, scale, table, xyz, bound + 1, false, at::Tensor(), {}), c10::Error);
  EXPECT_THROW(model::octreeWindowAttention(qkv, H, scale, table, xyz, bound, false, at::Tensor(), {-1, 0, -1, -1, -1}),
               c10::Error);  // a mask row that is not there
}

TEST(TrainingStep, StochasticDepthOnlyInTrainModeWhenEnabled) {
  auto cfg = compactConfig();
  cfg.drop_path = 0.5;
  model::HotFormerLocNet net(cfg);
  net->initialise(4);
  std::vector<PointMatrix> clouds;
  for (int i = 0; i < 4; ++i) clouds.push_back(preparePoints(sceneAt(6.0 * i, i), PreprocessingOptions()));
  const at::Device cpu(at::kCPU);
  net->eval();
  const auto reference = embedChunks(*net, {clouds}, cpu);
  net->train();
  EXPECT_EQ((embedChunks(*net, {clouds}, cpu) - reference).abs().max().item<double>(), 0.0);  // not enabled yet
  EXPECT_FALSE(net->isStochastic());
  net->enableStochasticDepth(true);
  EXPECT_TRUE(net->isStochastic());
  at::manual_seed(1);
  const auto a = embedChunks(*net, {clouds}, cpu);
  const auto b = embedChunks(*net, {clouds}, cpu);
  EXPECT_GT((a - b).abs().max().item<double>(), 1e-4);  // fresh per-cloud draws each pass
  at::manual_seed(1);
  EXPECT_EQ((embedChunks(*net, {clouds}, cpu) - a).abs().max().item<double>(), 0.0);  // seeded
  // Stage 1 from kept plain contexts falls back to LibTorch's forward, which draws the same masks.
  at::manual_seed(1);
  const auto kept = buildChunkContexts({clouds}, cfg, cpu, true);
  ASSERT_TRUE(kept[0].plain.has_value());
  EXPECT_EQ((embedContexts(*net, kept) - a).abs().max().item<double>(), 0.0);
  net->eval();
  EXPECT_FALSE(net->isStochastic());
  EXPECT_LT((embedContexts(*net, kept) - reference).abs().max().item<double>(), 1e-5);  // the inference network
  EXPECT_EQ((embedChunks(*net, {clouds}, cpu) - reference).abs().max().item<double>(), 0.0);
}

TEST(TrainingTrainer, TrainsWritesOfficialCheckpointsAndResumes) {
  setNumThreads(2);
  const TempDir scratch;
  const std::string& dir = scratch.path();
  const auto manifest = syntheticDataset(dir);
  // Straight through 2 epochs.
  Trainer straight(tinyOptions(dir + "/a"), manifest);
  std::vector<std::string> lines;
  straight.setProgressCallback([&](const std::string& l) { lines.push_back(l); });
  const auto rec = straight.train();
  ASSERT_EQ(rec.size(), 3u);  // the untrained validation, then 2 epochs
  EXPECT_EQ(rec[0].epoch, 0);
  EXPECT_TRUE(rec[0].validated);
  EXPECT_EQ(rec[2].epoch, 2);
  EXPECT_GT(rec[1].clouds, 0);
  EXPECT_GT(rec[1].clouds_per_second, 0.0);
  EXPECT_TRUE(std::isfinite(rec[1].loss));
  EXPECT_TRUE(rec[2].validated);
  EXPECT_EQ(rec[2].validation.num_queries, 8u);
  EXPECT_FALSE(lines.empty());
  for (const char* f : {"latest.ckpt", "best.ckpt", "final.ckpt", "e1.ckpt", "e2.ckpt", "training_log.csv",
                        "training_curves.png"})
    EXPECT_EQ(access((dir + "/a/" + f).c_str(), R_OK), 0) << f;
  std::ifstream log(dir + "/a/training_log.csv");
  std::string line;
  int rows = 0;
  while (std::getline(log, line)) ++rows;
  EXPECT_EQ(rows, 4);  // header + epochs 0, 1, 2

  // The official layout, and the inference model loads it and reproduces the trainer's descriptors.
  const auto top = io::loadTorchArchive(dir + "/a/final.ckpt");
  for (const char* key : {"epoch", "model_state_dict", "optim_state_dict", "sched_state_dict", "best_avg_AR_1"})
    EXPECT_NE(top.toDict().find(key), nullptr) << key;
  EXPECT_EQ(top.toDict().find("epoch")->toInt(), 2);
  EXPECT_TRUE(top.toDict().find("model_state_dict")->toDict().ordered);
  PCL_HFL_EXPECT_TORCH_LOADABLE(dir + "/a/final.ckpt", "\"scheduler_last_epoch\": 2");
  HotFormerLoc loaded(compactConfig());
  loaded.loadWeights(dir + "/a/final.ckpt");
  const std::vector<PointMatrix> probe = {sceneAt(85.0, 17)};
  const auto ours = straight.describe(probe);
  Octree octree(compactConfig().octree_depth);
  octree.build({preparePoints(probe[0], PreprocessingOptions())});
  const auto theirs = loaded.computeDescriptors(octree);
  ASSERT_EQ(ours.size(), theirs.size());
  double diff = 0.0;
  for (std::size_t i = 0; i < ours.size(); ++i) diff = std::max(diff, std::abs(double(ours[i]) - theirs[i]));
  EXPECT_LT(diff, 1e-6);
  // Training changed the weights: against the same trainer before its first step.
  Trainer untrained(tinyOptions(dir + "/untrained"), manifest);
  const auto before = untrained.describe(probe);
  ASSERT_EQ(before.size(), ours.size());
  double moved = 0.0;
  for (std::size_t i = 0; i < ours.size(); ++i) moved = std::max(moved, std::abs(double(before[i]) - theirs[i]));
  EXPECT_GT(moved, 1e-4);

  // One epoch, then resume for the second: the same model as the straight run.
  auto o1 = tinyOptions(dir + "/b");
  o1.epochs = 1;
  Trainer first(o1, manifest);
  first.train();
  auto o2 = tinyOptions(dir + "/c");
  o2.resume = dir + "/b/latest.ckpt";
  Trainer resumed(o2, manifest);
  EXPECT_EQ(resumed.getEpoch(), 1);
  const auto rec2 = resumed.train();
  ASSERT_EQ(rec2.size(), 1u);
  EXPECT_EQ(rec2[0].epoch, 2);
  EXPECT_NEAR(rec2[0].loss, rec[2].loss, 1e-4);
  const auto again = resumed.describe(probe);
  double resume_diff = 0.0;
  for (std::size_t i = 0; i < ours.size(); ++i) resume_diff = std::max(resume_diff, std::abs(double(ours[i]) - again[i]));
  EXPECT_LT(resume_diff, 1e-4);
  // The resumed log holds the whole history.
  std::ifstream log2(dir + "/c/training_log.csv");
  rows = 0;
  while (std::getline(log2, line)) ++rows;
  EXPECT_EQ(rows, 4);

  // Resuming with another preprocessing would train a different input: each recorded setting is compared.
  auto refused = [&](const std::function<void(TrainerOptions&)>& change, const std::string& what) {
    auto o = tinyOptions(dir + "/d");
    o.resume = dir + "/b/latest.ckpt";
    change(o);
    try {
      Trainer t(o, manifest);
      ADD_FAILURE() << what << ": resumed";
    } catch (const InvalidInputError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  refused([](TrainerOptions& o) { o.model.crop_radius = 30.0; }, "crop radius 0, this run asks for 30");
  refused([](TrainerOptions& o) { o.model.octree_depth += 1; }, "octree depth");
  refused([](TrainerOptions& o) { o.model.yaw_alignment = "principal_axis"; }, "yaw alignment");
  refused([](TrainerOptions& o) { o.model.coordinates = "cylindrical"; }, "coordinates");
  refused([](TrainerOptions& o) { o.model.height_band = 2.0; }, "height band");
  refused(
      [](TrainerOptions& o) {
        o.model.crop_radius = 30.0;
        o.model.normalize_centre = "sensor";
      },
      "normalization centre bbox, this run asks for sensor");
}

// The recipe learns: on the synthetic stretch (places 5 m apart, positives within 7 m) the training loss of the last
// epochs is well below the first's. Not a figure of the model, a check that the gradients point downhill.
TEST(TrainingTrainer, LossFallsOnATinyProblem) {
  setNumThreads(2);
  const TempDir scratch;
  const auto manifest = syntheticDataset(scratch.path());
  auto o = tinyOptions(scratch.path() + "/run");
  // Plain gradient steps: no augmentation and no stochastic depth (their noise hides a trend over so few steps),
  // batches of 4 (4 steps per epoch).
  o.epochs = 12;
  o.batch_size = 4;
  o.batch_split_size = 4;
  o.schedule.warmup_epochs = 0;
  o.augmentation.mode = 0;
  o.augmentation.set_mode = 0;
  o.model.drop_path = 0.0;
  o.val_every = 100;  // validation only before and after
  o.save_every = 100;
  Trainer trainer(o, manifest);
  const auto rec = trainer.train();
  std::vector<double> losses;
  for (const auto& r : rec)
    if (r.epoch > 0) losses.push_back(r.loss);
  ASSERT_EQ(losses.size(), 12u);
  for (double l : losses) ASSERT_TRUE(std::isfinite(l));
  const double first = 0.5 * (losses[0] + losses[1]), last = 0.5 * (losses[10] + losses[11]);
  std::printf("[training] loss by epoch:");
  for (double l : losses) std::printf(" %.4f", l);
  std::printf("\n");
  EXPECT_LT(last, 0.7 * first) << "first two " << first << ", last two " << last;
}

TEST(TrainingTrainer, CloudsReadFromDiskAtEveryUseGiveTheSameRun) {
  setNumThreads(2);
  const TempDir scratch;
  const std::string& dir = scratch.path();
  const auto manifest = syntheticDataset(dir);
  auto run = [&](std::size_t cache_bytes, const std::string& out, std::size_t expect_cached) {
    auto o = tinyOptions(dir + "/" + out);
    o.epochs = 1;
    o.val_rotate_queries = true;
    o.cloud_cache_bytes = cache_bytes;
    Trainer t(o, manifest);
    EXPECT_EQ(t.numClouds(), 24u);
    EXPECT_EQ(t.numCachedClouds(), expect_cached);
    const auto rec = t.train();
    return std::make_pair(rec, t.describe({sceneAt(12.0, 99)}));
  };
  const auto kept = run(std::size_t(1) << 30, "kept", 24), streamed = run(0, "streamed", 0);
  ASSERT_EQ(kept.first.size(), streamed.first.size());
  for (std::size_t e = 0; e < kept.first.size(); ++e) {
    const auto &a = kept.first[e], &b = streamed.first[e];
    if (std::isfinite(a.loss)) EXPECT_EQ(a.loss, b.loss) << e;
    EXPECT_EQ(a.validation.ar1, b.validation.ar1) << e;
    EXPECT_EQ(a.validation.mrr, b.validation.mrr) << e;
  }
  EXPECT_EQ(kept.second, streamed.second);  // the same weights
  // A budget for some of them keeps a prefix of the train split.
  auto o = tinyOptions(dir + "/part");
  o.cloud_cache_bytes = std::size_t(sceneAt(0.0, 0).size() * sizeof(float));
  EXPECT_EQ(Trainer(o, manifest).numCachedClouds(), 1u);
}

// Loading overlapped with the steps does the same work in the same order as serial loading: identical losses,
// validations and weights, with stochastic depth on (its draws stay on the training thread).
TEST(TrainingTrainer, OverlappedLoadingGivesTheSerialRun) {
  setNumThreads(1);
  const TempDir scratch;
  const std::string& dir = scratch.path();
  const auto manifest = syntheticDataset(dir);
  auto run = [&](bool overlap, const std::string& out) {
    auto o = tinyOptions(dir + "/" + out);
    o.model.drop_path = 0.3;
    o.overlap_loading = overlap;
    Trainer t(o, manifest);
    const auto rec = t.train();
    return std::make_pair(rec, t.describe({sceneAt(12.0, 99)}));
  };
  const auto serial = run(false, "serial"), overlapped = run(true, "overlapped");
  ASSERT_EQ(serial.first.size(), 3u);
  ASSERT_EQ(overlapped.first.size(), 3u);
  for (std::size_t e = 1; e < 3; ++e) {
    const auto &a = serial.first[e], &b = overlapped.first[e];
    ASSERT_TRUE(std::isfinite(a.loss));
    EXPECT_EQ(a.loss, b.loss) << e;
    EXPECT_EQ(a.validation.ar1, b.validation.ar1) << e;
    EXPECT_EQ(a.validation.mrr, b.validation.mrr) << e;
    EXPECT_GT(a.train_cpu_seconds, 0.0);
    EXPECT_GT(b.phases.forward + b.phases.backward, 0.0);
  }
  EXPECT_EQ(serial.second, overlapped.second);  // the same weights
}

// Validation and Trainer::describe run the inference library's network over the training weights: the LibTorch
// network with those weights gives the same descriptors up to float rounding (their sums run in another order).
TEST(TrainingTrainer, ValidationDescriptorsMatchTheTorchNetwork) {
  setNumThreads(1);
  const TempDir scratch;
  const std::string& dir = scratch.path();
  const auto manifest = syntheticDataset(dir);
  Trainer t(oneEpochOptions(dir + "/run"), manifest);
  t.train();
  const std::vector<PointMatrix> probe = {sceneAt(12.0, 99), sceneAt(41.0, 7), sceneAt(77.0, 3)};
  const auto ours = t.describe(probe);
  model::HotFormerLocNet net(compactConfig());
  model::loadWeightsFiles(*net, {dir + "/run/final.ckpt"});
  net->eval();
  std::vector<PointMatrix> prepared;
  for (const auto& p : probe) prepared.push_back(preparePoints(p, compactConfig().preprocessing()));
  const auto torch_desc = embedChunks(*net, {{prepared[0]}, {prepared[1]}, {prepared[2]}}, at::Device(at::kCPU));
  ASSERT_EQ(static_cast<std::size_t>(torch_desc.numel()), ours.size());
  const auto theirs = torch_desc.contiguous();
  double diff = 0.0, largest = 0.0;
  for (std::size_t i = 0; i < ours.size(); ++i) {
    diff = std::max(diff, std::abs(double(ours[i]) - theirs.data_ptr<float>()[i]));
    largest = std::max(largest, std::abs(double(ours[i])));
  }
  EXPECT_GT(largest, 1e-2);
  EXPECT_LT(diff, 1e-5);
}

TEST(TrainingTrainer, MesaKeepsAnEmaTeacherInTheCheckpoint) {
  setNumThreads(2);
  const TempDir scratch;
  const std::string& dir = scratch.path();
  const auto manifest = syntheticDataset(dir);
  auto o = oneEpochOptions(dir + "/m");
  o.mesa = 1.0;
  o.mesa_start_ratio = 0.0;  // active from the first epoch
  o.ema_decay = 0.5;         // so the teacher visibly moves
  Trainer t(o, manifest);
  const auto rec = t.train();
  ASSERT_EQ(rec.size(), 1u);
  EXPECT_TRUE(std::isfinite(rec[0].loss));
  const auto top = io::loadTorchArchive(dir + "/m/final.ckpt");
  const auto* ema = top.toDict().find("model_ema_state_dict");
  ASSERT_NE(ema, nullptr);
  ASSERT_FALSE(ema->toDict().items().empty());
  EXPECT_EQ(ema->toDict().items().front().first.toString().rfind("module.", 0), 0u);
  // The teacher lies between the initial and the trained weights: descriptors differ from both.
  const auto sd_model = model::loadStateDict(dir + "/m/final.ckpt", model::CheckpointEntry::Model);
  const auto sd_ema = model::loadStateDict(dir + "/m/final.ckpt", model::CheckpointEntry::ModelEma);
  ASSERT_EQ(sd_model.size(), sd_ema.size());
  double diff = 0.0;
  for (std::size_t i = 0; i < sd_model.size(); ++i) {
    ASSERT_EQ(sd_model[i].name, sd_ema[i].name);
    diff = std::max(diff, (sd_model[i].tensor - sd_ema[i].tensor).abs().max().item<double>());
  }
  EXPECT_GT(diff, 0.0);
  // A MESA run resumes from it.
  auto r = o;
  r.output_dir = dir + "/m2";
  r.epochs = 2;
  r.resume = dir + "/m/final.ckpt";
  Trainer resumed(r, manifest);
  EXPECT_EQ(resumed.train().size(), 1u);
}

TEST(TrainingTrainer, RejectsUnusableSetups) {
  const TempDir scratch;
  const std::string& dir = scratch.path();
  const auto manifest = syntheticDataset(dir);
  auto o = tinyOptions("");
  o.tuples.positive_distance = 1.0;  // clouds are 5 m apart: no positives
  o.tuples.negative_distance = 20.0;
  EXPECT_THROW(Trainer(o, manifest), InvalidInputError);
  auto c = tinyOptions("");
  c.model.crop_radius = 0.01;  // nothing of the synthetic scenes lies within 1 cm of the sensor
  EXPECT_THROW(Trainer(c, manifest), InvalidInputError);
  auto d = tinyOptions("");
  d.device = "tpu";
  EXPECT_THROW(Trainer(d, manifest), InvalidInputError);
  if (!Trainer::cudaAvailable()) {
    d.device = "cuda";
    EXPECT_THROW(Trainer(d, manifest), InvalidInputError);
    d.device = "auto";  // falls back to the CPU
    EXPECT_NO_THROW(Trainer(d, manifest));
  }
}
