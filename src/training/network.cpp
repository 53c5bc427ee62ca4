// SPDX-License-Identifier: BSD-3-Clause
#include "training/network.h"

#include "model/inference_kernels.h"
#include "model/inference_network.h"
#include "model/network_weights.h"
#include "training/gather.h"
#include "training/gradient_checkpoint.h"

#include <algorithm>
#include <cmath>

#include <ATen/CPUGeneratorImpl.h>
#include <torch/nn/init.h>
#include <torch/utils.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace model {
namespace {

at::Tensor padRows(const at::Tensor& x, std::int64_t rows) {
  return rows == x.size(0) ? x : at::constant_pad_nd(x, {0, 0, 0, rows - x.size(0)});
}

/** 1/sqrt(head dim) of qkv (..., 3C). */
double attentionScale(const at::Tensor& qkv, int heads) {
  return 1.0 / std::sqrt(static_cast<double>(qkv.size(-1) / 3 / heads));
}

/** softmax(q*scale @ k^T + bias) @ v over qkv (..., T, 3C) laid out as the official (T, 3, H, C/H), differentiable
 *  (training; inference runs windowAttention of inference_kernels.h).
 *  \param bias broadcastable to (W, H, T, T), or undefined. \param leaky/leaky_mask windows needing the id mask. */
at::Tensor attentionCore(const at::Tensor& qkv, int heads, const at::Tensor& bias, const at::Tensor& leaky,
                         const at::Tensor& leaky_mask) {
  const std::int64_t W = qkv.size(0), T = qkv.size(1), C = qkv.size(2) / 3, d = C / heads;
  const auto parts = qkv.view({W, T, 3, heads, d}).permute({2, 0, 3, 1, 4});
  auto attn = at::matmul(parts[0] * attentionScale(qkv, heads), parts[1].transpose(-2, -1));
  if (bias.defined()) attn = attn + bias;
  if (leaky.defined() && leaky.numel() > 0)
    attn.index_add_(0, leaky, leaky_mask.expand({leaky.size(0), heads, T, T}).contiguous());
  attn = at::softmax(attn, -1);
  return at::matmul(attn, parts[2]).transpose(1, 2).reshape({W, T, C});
}

/** Cloud index of every row of a depth (rows are batch-major). */
at::Tensor rowClouds(const std::vector<std::int64_t>& counts, const at::Device& device) {
  const auto c = at::tensor(at::ArrayRef<std::int64_t>(counts), at::kLong);
  return at::repeat_interleave(at::arange(static_cast<std::int64_t>(counts.size()), at::kLong), c).to(device);
}

/** One OctreeDropPath draw: per cloud 0 (branch dropped) or 1/(1-p). */
at::Tensor dropMask(std::int64_t clouds, double p, const at::TensorOptions& options) {
  const double keep = 1.0 - p;
  return at::floor(at::rand({clouds}, options) + keep) / keep;
}

/** Scales each row of \p branch by the mask entry of its cloud. */
at::Tensor perCloud(const at::Tensor& branch, const at::Tensor& mask, const at::Tensor& row_cloud) {
  return branch * mask.index_select(0, row_cloud).unsqueeze(1);
}


}  // namespace

// ---------------------------------------------------------------------------------------------------- primitives

LayerNormImpl::LayerNormImpl(const LayerNormSpec& spec) {
  weight = register_parameter("weight", at::empty({spec.dim}));
  bias = register_parameter("bias", at::empty({spec.dim}));
}

at::Tensor LayerNormImpl::forwardAdd(const at::Tensor& x, const at::Tensor& skip) {
  if (x.device().is_cpu() && x.scalar_type() == at::kFloat) return layerNormalization(x, weight, bias, skip, eps);
  const auto y = at::layer_norm(x, {weight.size(0)}, weight, bias, eps);
  return skip.defined() ? skip + y : y;
}

LinearImpl::LinearImpl(const LinearSpec& spec) {
  weight = register_parameter("weight", at::empty({spec.out, spec.in}));
  bias = register_parameter("bias", at::empty({spec.out}));
}

at::Tensor LinearImpl::forward(const at::Tensor& x) {
  if (x.device().is_cpu() && x.scalar_type() == at::kFloat) return linearProduct(x, weight, bias, bf16_products);
  return at::linear(x, weight, bias);
}

OctreeConvImpl::OctreeConvImpl(const ConvSpec& spec) {
  weights = register_parameter("weights", at::empty({spec.kdim, spec.in, spec.out}));
  if (spec.bias) bias = register_parameter("bias", at::empty({spec.out}));
}

at::Tensor OctreeConvImpl::forward(const at::Tensor& x, const at::Tensor& idx) {
  // Gather (rows, k*Cin) and multiply once by W viewed as (k*Cin, Cout), as ocnn does; in row chunks so the gather
  // buffer stays small enough for the allocator to reuse (large buffers are fresh mmaps, i.e. page faults).
  const auto w = weights.view({-1, weights.size(2)});
  const std::int64_t rows = idx.size(0), kdim = idx.size(1);
  const std::int64_t chunk = std::max<std::int64_t>(256, chunkBytes() / (kdim * x.size(1) * 4));
  if (x.device().is_cpu() && idx.scalar_type() == at::kInt)
    return octreeConvolution(x, idx, w, bias, chunk, bf16_products);
  const auto xz = withZeroRow(x);
  auto conv = [&](std::int64_t first, std::int64_t n) {
    const auto g = xz.index_select(0, idx.narrow(0, first, n).reshape({-1})).view({n, -1});
    return bias.defined() ? at::addmm(bias, g, w) : at::mm(g, w);
  };
  if (rows <= chunk) return conv(0, rows);
  std::vector<at::Tensor> parts;
  for (std::int64_t s = 0; s < rows; s += chunk) parts.push_back(conv(s, std::min(chunk, rows - s)));
  return at::cat(parts, 0);
}

OctreeDWConvImpl::OctreeDWConvImpl(const DepthwiseSpec& spec) {
  weights = register_parameter("weights", at::empty({27, 1, spec.channels}));
}

at::Tensor OctreeDWConvImpl::forward(const at::Tensor& x, const TensorDepthTables& dt) {
  const auto w = weights.view({27, -1});
  if (x.device().is_cpu()) return depthwiseConvolution(x.to(at::kFloat), dt.neighbours, w);  // the inference kernel
  // Slot by slot: (N, C) buffers stay cache-sized instead of one (N, 27, C) gather.
  const auto xz = withZeroRow(x);
  auto out = xz.index_select(0, dt.neighbours_t[0]) * w[0];
  for (int k = 1; k < 27; ++k) out.addcmul_(xz.index_select(0, dt.neighbours_t[k]), w[k]);
  return out;
}

ConvNormImpl::ConvNormImpl(const ConvNormSpec& spec) : relu(spec.relu) {
  conv = register_module("conv", OctreeConv(spec.conv));
  norm = register_module("norm", LayerNorm(spec.norm));
}

at::Tensor ConvNormImpl::forward(const at::Tensor& x, const at::Tensor& idx) {
  auto y = norm->forward(conv->forward(x, idx));
  return relu ? at::relu(y) : y;
}

CpeImpl::CpeImpl(const CpeSpec& spec) {
  conv = register_module("conv", OctreeDWConv(spec.conv));
  norm = register_module("norm", LayerNorm(spec.norm));
}

at::Tensor CpeImpl::forward(const at::Tensor& x, const TensorDepthTables& dt, const at::Tensor& skip) {
  return norm->forwardAdd(conv->forward(x, dt), skip);
}

MlpImpl::MlpImpl(const MlpSpec& spec) {
  fc1 = register_module("fc1", Linear(spec.fc1));
  fc2 = register_module("fc2", Linear(spec.fc2));
}

at::Tensor MlpImpl::forward(const at::Tensor& x, const at::Tensor& skip) {
  const auto y = fc2->forward(at::gelu(fc1->forward(x)));
  return skip.defined() ? skip + y : y;
}

RpeImpl::RpeImpl(int rows, int heads) { rpe_table = register_parameter("rpe_table", at::empty({rows, heads})); }

void RpeImpl::check(const TensorWindowLayout& wl) const {
  if (rpe_table.size(0) != wl.rpe_rows)
    throw ModelError("RPE table of " + std::to_string(rpe_table.size(0)) + " rows used with a window layout of " +
                     std::to_string(wl.rpe_rows));
}

void RpeImpl::kernelBias(const TensorWindowLayout& wl, RpeBias& b) const {
  check(wl);
  b.table = rpe_table.data_ptr<float>();
  b.heads = rpe_table.size(1);
  b.xyz = wl.rpe_xyz.data_ptr<std::int64_t>();
  b.rows = wl.rpe_rows;
  b.bound = wl.rpe_bound;
  b.relay = wl.relay;
}

at::Tensor RpeImpl::forward(const TensorWindowLayout& wl, std::int64_t first, std::int64_t count) {
  check(wl);
  // Other devices (on the CPU, attend's fused kernels read the table themselves). Sum of the three per-axis rows
  // per (i, j) as one embedding-bag gather; row of axis a for token pair (i, j): a * R + clamp(xyz_i - xyz_j, -bnd,
  // bnd) + bnd. The relay token's index points at an appended zero row.
  const auto table = wl.relay ? withZeroRow(rpe_table) : rpe_table;
  const std::int64_t T = wl.length, H = rpe_table.size(1), pairs = count * T * T, bnd = wl.rpe_bound;
  const auto xyz = wl.rpe_xyz.narrow(0, first, count);
  auto idx = (xyz.unsqueeze(2) - xyz.unsqueeze(1)).clamp_(-bnd, bnd) +
             (at::arange(3, xyz.options()) * (2 * bnd + 1) + bnd);  // (count, T, T, 3)
  if (wl.relay) {
    idx.select(1, 0).fill_(wl.rpe_rows);
    idx.select(2, 0).fill_(wl.rpe_rows);
  }
  idx = idx.view({-1});
  const auto offsets = at::arange(0, pairs * 3, 3, idx.options());  // on the index tensor's device
  const auto bias = std::get<0>(at::embedding_bag(table, idx, offsets, false, /*mode=sum*/ 0));
  return bias.view({count, T, T, H}).permute({0, 3, 1, 2});
}

OctreeAttentionImpl::OctreeAttentionImpl(const AttentionSpec& spec) : heads(spec.heads) {
  qkv = register_module("qkv", Linear(spec.qkv));
  proj = register_module("proj", Linear(spec.proj));
  rpe = register_module("rpe", Rpe(spec.rpe_rows, spec.heads));
}

void OctreeAttentionImpl::attend(const TensorWindowLayout& wl,
                                 const std::function<at::Tensor(std::int64_t, std::int64_t)>& qkv_of,
                                 const std::function<void(std::int64_t, std::int64_t, const at::Tensor&)>& emit) {
  const std::int64_t T = wl.length, nw = wl.num_windows, dil = wl.dilation;
  // Logits/bias chunks are sized by chunk_bytes; the qkv and proj GEMMs get ~2048 rows per call at the default
  // (chunk_bytes / 512, at most 2048): 512-row calls cost ~10% of the forward here. Tiny chunk_bytes (tests) make
  // both levels one dilation block. Without autograd the fused kernel keeps no logits: only the GEMM chunks remain.
  // With autograd on the CPU the fused kernel keeps the probabilities for its own backward (octreeWindowAttention).
  const bool fused = rpe->rpe_table.device().is_cpu() && rpe->rpe_table.scalar_type() == at::kFloat;
  const bool trainable = fused && at::GradMode::is_enabled();
  const std::int64_t bytes = chunkBytes();
  const std::int64_t fit = std::max<std::int64_t>(1, bytes / (heads * T * T * 4));
  const std::int64_t inner = std::max<std::int64_t>(1, fit / dil) * dil;
  const std::int64_t gemm_rows = std::min<std::int64_t>(2048, bytes / 512);
  const std::int64_t gemm_windows = (gemm_rows / T + dil) / dil * dil;
  const std::int64_t outer = fused ? gemm_windows : std::max(inner, gemm_windows);
  const auto& leaky = wl.leaky_list;
  RpeBias bias;
  if (fused) rpe->kernelBias(wl, bias);
  const float* masks = wl.leaky_mask.numel() ? wl.leaky_mask.data_ptr<float>() : nullptr;
  for (std::int64_t s = 0; s < nw; s += outer) {
    const std::int64_t n = std::min(outer, nw - s);
    const auto qkv = qkv_of(s, n);
    const auto lo = std::lower_bound(leaky.begin(), leaky.end(), s) - leaky.begin();
    const auto hi = std::lower_bound(leaky.begin(), leaky.end(), s + n) - leaky.begin();
    if (fused) {
      std::vector<std::int64_t> mask_of(hi > lo ? static_cast<std::size_t>(n) : 0, -1);
      for (auto l = lo; l < hi; ++l) mask_of[static_cast<std::size_t>(leaky[l] - s)] = l;
      if (trainable) {
        emit(s, n, octreeWindowAttention(qkv, heads, attentionScale(qkv, heads), rpe->rpe_table,
                                         wl.rpe_xyz.narrow(0, s, n), wl.rpe_bound, wl.relay, wl.leaky_mask,
                                         std::move(mask_of)));
        continue;
      }
      RpeBias chunk = bias;
      chunk.xyz += s * T * 3;
      const auto q = qkv.contiguous();
      const std::int64_t C = q.size(2) / 3;
      auto out = at::empty({n, T, C}, q.options());
      windowAttention(q.data_ptr<float>(), n, T, C, heads, static_cast<float>(attentionScale(q, heads)), &chunk,
                      masks, mask_of, out.data_ptr<float>());
      emit(s, n, out);
      continue;
    }
    std::vector<at::Tensor> parts;
    for (std::int64_t i = 0; i < n; i += inner) {
      const std::int64_t m = std::min(inner, n - i), first = s + i;
      const auto l0 = std::lower_bound(leaky.begin() + lo, leaky.begin() + hi, first) - leaky.begin();
      const auto l1 = std::lower_bound(leaky.begin() + lo, leaky.begin() + hi, first + m) - leaky.begin();
      at::Tensor lk, lm;
      if (l1 > l0) {
        lk = wl.leaky.narrow(0, l0, l1 - l0) - first;
        lm = wl.leaky_mask.narrow(0, l0, l1 - l0);
      }
      parts.push_back(attentionCore(qkv.narrow(0, i, m), heads, rpe->forward(wl, first, m), lk, lm));
    }
    emit(s, n, parts.size() == 1 ? parts[0] : at::cat(parts, 0));
  }
}

// ---------------------------------------------------------------------------------------------------- blocks

OctFormerBlockImpl::OctFormerBlockImpl(const AttentionBlockSpec& spec) : dilation(spec.dilation) {
  norm1 = register_module("norm1", LayerNorm(spec.norm1));
  attention = register_module("attention", OctreeAttention(spec.attention));
  norm2 = register_module("norm2", LayerNorm(spec.norm2));
  mlp = register_module("mlp", Mlp(spec.mlp));
  cpe = register_module("cpe", Cpe(spec.cpe));
}

at::Tensor OctFormerBlockImpl::attentionBranch(const at::Tensor& x, const TensorWindowLayout& wl) {
  const std::int64_t N = x.size(0), C = x.size(1), K = wl.patch, dil = wl.dilation;
  std::vector<at::Tensor> parts;
  // Windows [s, s+n) hold tokens [s*K, (s+n)*K), zero-padded past N (every chunk holds a real token); dilated
  // windows take every dil-th token of a block of K*dil tokens.
  auto rows = [&](std::int64_t s, std::int64_t n) { return std::min(n * K, N - s * K); };
  attention->attend(
      wl,
      [&](std::int64_t s, std::int64_t n) {
        const auto qkv = padRows(attention->qkv->forward(norm1->forward(x.narrow(0, s * K, rows(s, n)))), n * K);
        return dil == 1 ? qkv.view({n, K, 3 * C})
                        : qkv.view({n / dil, K, dil, 3 * C}).transpose(1, 2).reshape({n, K, 3 * C});
      },
      [&](std::int64_t s, std::int64_t n, const at::Tensor& o) {
        const auto tokens = (dil == 1 ? o.reshape({n * K, C})
                                      : o.view({n / dil, dil, K, C}).transpose(1, 2).reshape({n * K, C}))
                                .narrow(0, 0, rows(s, n));
        parts.push_back(attention->proj->forward(tokens));
      });
  return parts.size() == 1 ? parts[0] : at::cat(parts, 0);
}

at::Tensor OctFormerBlockImpl::forward(at::Tensor x, const TensorWindowLayout& wl, const TensorDepthTables& dt) {
  x = cpe->forward(x, dt, x);  // x + CPE(x)
  auto a = attentionBranch(x, wl);
  if (is_training() && drop_path > 0.0) {
    const auto rows = rowClouds(dt.batch_count, x.device());
    const auto b = static_cast<std::int64_t>(dt.batch_count.size());
    x = x + perCloud(a, dropMask(b, drop_path, x.options()), rows);
    return x + perCloud(mlp->forward(norm2->forward(x)), dropMask(b, drop_path, x.options()), rows);
  }
  x = x + a;
  a.reset();
  return mlp->forward(norm2->forward(x), x);
}

HosaBlockImpl::HosaBlockImpl(const AttentionBlockSpec& spec) {
  norm1 = register_module("norm1", LayerNorm(spec.norm1));
  attention = register_module("attention", OctreeAttention(spec.attention));
  norm2 = register_module("norm2", LayerNorm(spec.norm2));
  mlp = register_module("mlp", Mlp(spec.mlp));
  cpe = register_module("cpe", Cpe(spec.cpe));
}

std::pair<at::Tensor, at::Tensor> HosaBlockImpl::attentionBranch(const at::Tensor& x, const at::Tensor& rt,
                                                                 const TensorWindowLayout& wl) {
  const std::int64_t N = x.size(0), C = x.size(1), K = wl.patch;
  const auto qkv_rt = attention->qkv->forward(norm1->forward(rt)).unsqueeze(1);
  std::vector<at::Tensor> x_parts, rt_parts;
  auto rows = [&](std::int64_t s, std::int64_t n) { return std::min(n * K, N - s * K); };
  attention->attend(
      wl,
      [&](std::int64_t s, std::int64_t n) {
        const auto qkv_x = padRows(attention->qkv->forward(norm1->forward(x.narrow(0, s * K, rows(s, n)))), n * K);
        return at::cat({qkv_rt.narrow(0, s, n), qkv_x.view({n, K, 3 * C})}, 1);  // relay token in front
      },
      [&](std::int64_t s, std::int64_t n, const at::Tensor& o) {
        const auto tokens = o.narrow(1, 1, K).reshape({n * K, C}).narrow(0, 0, rows(s, n));
        x_parts.push_back(attention->proj->forward(tokens));
        rt_parts.push_back(attention->proj->forward(o.select(1, 0)));
      });
  auto join = [](std::vector<at::Tensor>& p) { return p.empty() ? at::Tensor() : p.size() == 1 ? p[0] : at::cat(p, 0); };
  return {join(x_parts), join(rt_parts)};
}

std::pair<at::Tensor, at::Tensor> HosaBlockImpl::forward(at::Tensor x, at::Tensor rt, const TensorLevelLayout& ll,
                                                         const TensorDepthTables& dt) {
  const TensorWindowLayout& wl = ll.windows;
  x = cpe->forward(x, dt, x);  // x + CPE(x)
  auto [ax, art] = attentionBranch(x, rt, wl);
  if (is_training() && drop_path > 0.0) {
    // Local tokens and relay tokens of one cloud share its draw per branch, as the official batch ids do.
    const auto b = static_cast<std::int64_t>(dt.batch_count.size());
    const auto rows = rowClouds(dt.batch_count, x.device());
    const auto rt_rows = at::tensor(at::ArrayRef<std::int64_t>(ll.owner), at::kLong).to(x.device());
    auto m = dropMask(b, drop_path, x.options());
    x = x + perCloud(ax, m, rows);
    rt = rt + perCloud(art, m, rt_rows);
    m = dropMask(b, drop_path, x.options());
    x = x + perCloud(mlp->forward(norm2->forward(x)), m, rows);
    rt = rt + perCloud(mlp->forward(norm2->forward(rt)), m, rt_rows);
    return {x, rt};
  }
  x = x + ax;
  rt = rt + art;
  ax.reset();
  art.reset();
  x = mlp->forward(norm2->forward(x), x);
  rt = mlp->forward(norm2->forward(rt), rt);
  return {x, rt};
}

RtAttentionImpl::RtAttentionImpl(const AttentionSpec& spec) : heads(spec.heads) {
  qkv = register_module("qkv", Linear(spec.qkv));
  proj = register_module("proj", Linear(spec.proj));
}

at::Tensor RtAttentionImpl::forward(const at::Tensor& x, const at::Tensor& mask) {
  return proj->forward(attentionCore(qkv->forward(x), heads, mask, at::Tensor(), at::Tensor()));
}

RtsaBlockImpl::RtsaBlockImpl(const RtsaBlockSpec& spec) {
  norm1 = register_module("norm1", LayerNorm(spec.norm1));
  rt_attention = register_module("rt_attention", RtAttention(spec.attention));
  norm2 = register_module("norm2", LayerNorm(spec.norm2));
  mlp = register_module("mlp", Mlp(spec.mlp));
}

at::Tensor RtsaBlockImpl::forward(const at::Tensor& rts, const TensorRtsaLayout& rl) {
  const std::int64_t C = rts.size(1), B = rl.gather.size(0) / std::max<std::int64_t>(rl.length, 1);
  auto X = gatherRows(rts, rl.gather).view({B, rl.length, C});
  if (is_training() && drop_path > 0.0) {
    X = X + rt_attention->forward(norm1->forward(X), rl.mask) * dropMask(B, drop_path, X.options()).view({B, 1, 1});
    X = X + mlp->forward(norm2->forward(X)) * dropMask(B, drop_path, X.options()).view({B, 1, 1});
  } else {
    X = X + rt_attention->forward(norm1->forward(X), rl.mask);
    X = X + mlp->forward(norm2->forward(X));
  }
  return gatherRows(X.view({B * rl.length, C}), rl.scatter);
}

AdapeImpl::AdapeImpl(const MlpSpec& spec) { mlp = register_module("mlp", Mlp(spec)); }

RelayTokeniserImpl::RelayTokeniserImpl(const CpeSpec& spec) { cpe = register_module("cpe", Cpe(spec)); }

// ---------------------------------------------------------------------------------------------------- stages

PatchEmbedImpl::PatchEmbedImpl(const NetworkStructure& s) {
  convs = register_module("convs", torch::nn::ModuleList());
  downsamples = register_module("downsamples", torch::nn::ModuleList());
  for (std::size_t i = 0; i < s.stem_convs.size(); ++i) {
    conv_list.push_back(ConvNorm(s.stem_convs[i]));
    convs->push_back(conv_list.back());
    down_list.push_back(ConvNorm(s.stem_downsamples[i]));
    downsamples->push_back(down_list.back());
  }
  proj = register_module("proj", ConvNorm(s.stem_proj));
}

at::Tensor PatchEmbedImpl::forward(const TensorContext& ctx) {
  auto x = ctx.input_feature;
  for (int i = 0; i < 2; ++i) {
    const int d = ctx.depth - i;
    x = conv_list[i]->forward(x, ctx.tables.at(d).neighbours);
    x = down_list[i]->forward(x, ctx.tables.at(d - 1).children);
  }
  return proj->forward(x, ctx.tables.at(ctx.depth - 2).neighbours);
}

OctFormerStageImpl::OctFormerStageImpl(const NetworkStructure& s) {
  blocks = register_module("blocks", torch::nn::ModuleList());
  for (const auto& spec : s.octformer_blocks) {
    block_list.push_back(OctFormerBlock(spec));
    blocks->push_back(block_list.back());
  }
}

HotFormerStageImpl::HotFormerStageImpl(const NetworkStructure& s, bool grad_checkpoint_)
    : grad_checkpoint(grad_checkpoint_) {
  hosa_blocks = register_module("hosa_blocks", torch::nn::ModuleList());
  for (const auto& level : s.hosa_blocks) {
    torch::nn::ModuleList per_level;
    hosa_list.emplace_back();
    for (const auto& spec : level) {
      hosa_list.back().push_back(HosaBlock(spec));
      per_level->push_back(hosa_list.back().back());
    }
    hosa_blocks->push_back(per_level);
  }
  rtsa_blocks = register_module("rtsa_blocks", torch::nn::ModuleList());
  for (const auto& spec : s.rtsa_blocks) {
    rtsa_list.push_back(RtsaBlock(spec));
    rtsa_blocks->push_back(rtsa_list.back());
  }
  if (s.adape)
    rt_adape = register_module("rt_adape", Adape(s.rt_adape));
  else
    relay_tokeniser = register_module("relay_tokeniser", RelayTokeniser(s.relay_tokeniser));
  downsamples = register_module("downsamples", torch::nn::ModuleList());
  for (const auto& spec : s.level_downsamples) {
    down_list.push_back(ConvNorm(spec));
    downsamples->push_back(down_list.back());
  }
}

std::vector<at::Tensor> HotFormerStageImpl::forward(at::Tensor x, const TensorContext& ctx, TensorTaps* taps) {
  const std::size_t levels = ctx.levels.size();
  std::vector<at::Tensor> feats(levels), rts(levels);
  std::vector<std::int64_t> rt_counts(levels);
  feats[0] = x;
  for (std::size_t j = 0; j < levels; ++j) {
    const TensorLevelLayout& ll = ctx.levels[j];
    const TensorDepthTables& dt = ctx.tables.at(ll.depth);
    // Relay token = mean over the window's tokens of its owner cloud; without ADaPE the mean is of CPE features.
    const auto src = rt_adape ? feats[j] : relay_tokeniser->cpe->forward(feats[j], dt);
    const auto windows = padRows(src, ll.windows.num_padded).view({ll.windows.num_windows, ll.windows.patch, -1});
    rts[j] = at::bmm(ll.pool_weights, windows).squeeze(1);
    rt_counts[j] = rts[j].size(0);
    if (taps) (*taps)["relay_token_init_pre_adape_call" + std::to_string(j)] = rts[j];
    if (rt_adape) {
      const auto a = rt_adape->forward(ll.adape_stats);
      if (taps) (*taps)["adape_out_call" + std::to_string(j)] = a;
      rts[j] = rts[j] + a;
    }
    if (j + 1 < levels) {
      feats[j + 1] = down_list[j]->forward(feats[j], ctx.tables.at(ll.depth - 1).children);
      if (taps) (*taps)["pyramid_downsample" + std::to_string(j) + "_out"] = feats[j + 1];
    }
  }
  const bool recompute = grad_checkpoint && is_training();
  for (std::size_t i = 0; i < rtsa_list.size(); ++i) {
    auto rtsa = [block = rtsa_list[i].ptr(), layout = ctx.rtsa](const std::vector<at::Tensor>& in) {
      return std::vector<at::Tensor>{block->forward(in[0], layout)};
    };
    const auto all_rts = at::cat(rts, 0);
    rts = at::split_with_sizes(recompute ? checkpointed(rtsa, {all_rts})[0] : rtsa({all_rts})[0], rt_counts, 0);
    for (std::size_t j = 0; j < levels; ++j) {
      const auto tag = std::to_string(i);
      if (taps) (*taps)["rtsa" + tag + "_out[depth" + std::to_string(ctx.levels[j].depth) + "]"] = rts[j];
      auto hosa = [block = hosa_list[j][i].ptr(), level = ctx.levels[j],
                   tables = ctx.tables.at(ctx.levels[j].depth)](const std::vector<at::Tensor>& in) {
        const auto out = block->forward(in[0], in[1], level, tables);
        return std::vector<at::Tensor>{out.first, out.second};
      };
      const auto out = recompute ? checkpointed(hosa, {feats[j], rts[j]}) : hosa({feats[j], rts[j]});
      feats[j] = out[0];
      rts[j] = out[1];
      if (taps) {
        const auto name = "hosa_level" + std::to_string(j) + "_block" + tag + "_out#";
        (*taps)[name + "0"] = feats[j];
        (*taps)[name + "1"] = rts[j];
      }
    }
  }
  return feats;
}

BackboneImpl::BackboneImpl(const NetworkStructure& s, bool grad_checkpoint_)
    : grad_checkpoint(grad_checkpoint_), stage_depth(s.stage_depth) {
  patch_embed = register_module("patch_embed", PatchEmbed(s));
  octf_stage = register_module("octf_stage", torch::nn::ModuleList());
  stage = OctFormerStage(s);
  octf_stage->push_back(stage);
  downsample = register_module("downsample", torch::nn::ModuleList());
  down = ConvNorm(s.octformer_downsample);
  downsample->push_back(down);
  hotf_stage = register_module("hotf_stage", HotFormerStage(s, grad_checkpoint_));
}

std::vector<at::Tensor> BackboneImpl::forward(const TensorContext& ctx, TensorTaps* taps) {
  auto x = patch_embed->forward(ctx);
  if (taps) (*taps)["stem_out"] = x;
  const bool recompute = grad_checkpoint && is_training();
  for (std::size_t i = 0; i < stage->block_list.size(); ++i) {
    const auto& block = stage->block_list[i];
    auto run = [block = block.ptr(), windows = ctx.octf_windows.at(block->dilation),
                tables = ctx.tables.at(stage_depth)](const std::vector<at::Tensor>& in) {
      return std::vector<at::Tensor>{block->forward(in[0], windows, tables)};
    };
    x = recompute ? checkpointed(run, {x})[0] : run({x})[0];
    if (taps) (*taps)["octf_block" + std::to_string(i) + "_out#0"] = x;
  }
  x = down->forward(x, ctx.tables.at(stage_depth - 1).children);
  if (taps) (*taps)["octf_downsample_out"] = x;
  return hotf_stage->forward(x, ctx, taps);
}

// ---------------------------------------------------------------------------------------------------- pooling

AdaptivePoolingImpl::AdaptivePoolingImpl(const PoolingSpec& spec) {
  query = register_parameter("query", at::empty({spec.k, spec.dim}));
}

at::Tensor AdaptivePoolingImpl::forward(const at::Tensor& x, const TensorPoolLayout& pl) {
  const std::int64_t C = x.size(1);
  const auto X = gatherRows(x, pl.gather).view({-1, pl.length, C});
  auto logits = at::matmul(query, X.transpose(1, 2)) * (1.0 / std::sqrt(static_cast<double>(C)));
  if (pl.mask.defined()) logits = logits + pl.mask;
  return at::matmul(at::softmax(logits, -1), X);
}

MixerLayerImpl::MixerLayerImpl(const MixerLayerSpec& spec) {
  // Indices 0..3 as in the official nn.Sequential (index 2 is the parameter-free GELU).
  mix = register_module("mix", torch::nn::Sequential(LayerNorm(spec.norm), Linear(spec.fc1), torch::nn::GELU(),
                                                     Linear(spec.fc2)));
}

MixerImpl::MixerImpl(const MixerSpec& spec) {
  mix = register_module("mix", torch::nn::ModuleList());
  for (const auto& layer : spec.layers) {
    mix_list.push_back(MixerLayer(layer));
    mix->push_back(mix_list.back());
  }
  row_proj = register_module("row_proj", Linear(spec.row_proj));
  channel_proj = register_module("channel_proj", Linear(spec.channel_proj));
}

at::Tensor MixerImpl::forward(at::Tensor t) {
  for (auto& layer : mix_list) t = t + layer->mix->forward(t);
  t = channel_proj->forward(t.transpose(1, 2)).transpose(1, 2);  // over the token axis
  return row_proj->forward(t).flatten(1);
}

PyramidPoolingImpl::PyramidPoolingImpl(const NetworkStructure& s) {
  attpool = register_module("attpool", torch::nn::ModuleList());
  for (const auto& spec : s.pools) {
    pool_list.push_back(AdaptivePooling(spec));
    attpool->push_back(pool_list.back());
  }
  descriptor_extractor = register_module("descriptor_extractor", Mixer(s.mixer));
}

at::Tensor PyramidPoolingImpl::forward(const std::vector<at::Tensor>& feats, const TensorContext& ctx, TensorTaps* taps) {
  std::vector<at::Tensor> pooled;
  for (std::size_t j = 0; j < feats.size(); ++j) {
    pooled.push_back(pool_list[j]->forward(feats[j], ctx.pool[j]));
    if (taps) (*taps)["attpool" + std::to_string(j) + "_out"] = pooled.back();
  }
  auto out = descriptor_extractor->forward(at::cat(pooled, 1));
  if (taps) (*taps)["mixer_out"] = out;
  return out;
}

// ---------------------------------------------------------------------------------------------------- model

HotFormerLocNetImpl::HotFormerLocNetImpl(const ModelConfig& cfg) : config(cfg), structure(describeNetwork(cfg)) {
  config.validate();
  // The official wrappers HOTFormerLoc.backbone (HOTFormer) and .pooling (PoolingWrapper) hold no parameters of
  // their own; they only add the doubled prefixes.
  auto backbone = std::make_shared<torch::nn::Module>();
  backbone_impl = backbone->register_module("backbone", Backbone(structure, config.grad_checkpoint));
  register_module("backbone", backbone);
  auto pooling = std::make_shared<torch::nn::Module>();
  pooling_impl = pooling->register_module("pooling", PyramidPooling(structure));
  register_module("pooling", pooling);
}

std::vector<at::Tensor> HotFormerLocNetImpl::localFeatures(const TensorContext& ctx, TensorTaps* taps) {
  return backbone_impl->forward(ctx, taps);
}

at::Tensor HotFormerLocNetImpl::forward(const TensorContext& ctx, TensorTaps* taps) {
  auto d = pooling_impl->forward(localFeatures(ctx, taps), ctx, taps);
  if (config.normalize_embeddings) d = d / d.norm(2, {1}, true).clamp_min(1e-12);
  if (taps) (*taps)["descriptor"] = d;
  return d;
}

void HotFormerLocNetImpl::enableStochasticDepth(bool on) {
  auto& stage = *backbone_impl->stage;
  auto& hotf = *backbone_impl->hotf_stage;
  const std::size_t n0 = stage.block_list.size(), n1 = hotf.rtsa_list.size(), n = n0 + n1;
  auto rate = [&](std::size_t i) { return on && n > 1 ? config.drop_path * i / (n - 1) : 0.0; };
  for (std::size_t i = 0; i < n0; ++i) stage.block_list[i]->drop_path = rate(i);
  for (std::size_t i = 0; i < n1; ++i) {
    hotf.rtsa_list[i]->drop_path = rate(n0 + i);
    for (auto& level : hotf.hosa_list) level[i]->drop_path = rate(n0 + i);
  }
}

void HotFormerLocNetImpl::setProductPrecision(Precision precision) {
  product_precision = precision;
  const bool bf16 = precision == Precision::kBFloat16;
  for (const auto& m : modules()) {
    if (auto* lin = dynamic_cast<LinearImpl*>(m.get())) lin->bf16_products = bf16;
    if (auto* conv = dynamic_cast<OctreeConvImpl*>(m.get())) conv->bf16_products = bf16;
  }
}

bool HotFormerLocNetImpl::isStochastic() const {
  if (!is_training()) return false;
  const auto& stage = *backbone_impl->stage;
  const auto& hotf = *backbone_impl->hotf_stage;
  for (const auto& b : stage.block_list)
    if (b->drop_path > 0.0) return true;
  for (const auto& b : hotf.rtsa_list)
    if (b->drop_path > 0.0) return true;
  for (const auto& level : hotf.hosa_list)
    for (const auto& b : level)
      if (b->drop_path > 0.0) return true;
  return false;
}

void HotFormerLocNetImpl::initialise(std::uint64_t seed) {
  torch::NoGradGuard no_grad;
  auto gen = at::detail::createCPUGenerator(seed);
  auto trunc_normal = [&](at::Tensor& t, double std) { t.normal_(0.0, std, gen).clamp_(-2.0, 2.0); };
  for (const auto& item : named_modules()) {
    torch::nn::Module* m = item.value().get();
    if (auto* lin = dynamic_cast<LinearImpl*>(m)) {
      trunc_normal(lin->weight, 0.02);
      lin->bias.zero_();
    } else if (auto* conv = dynamic_cast<OctreeConvImpl*>(m)) {
      // ocnn's Xavier-uniform over (k, Cin, Cout).
      const double fan_in = conv->weights.size(0) * conv->weights.size(1);
      const double fan_out = conv->weights.size(0) * conv->weights.size(2);
      const double a = std::sqrt(3.0) * std::sqrt(2.0 / (fan_in + fan_out));
      conv->weights.uniform_(-a, a, gen);
      if (conv->bias.defined()) conv->bias.zero_();
    } else if (auto* dw = dynamic_cast<OctreeDWConvImpl*>(m)) {
      const double fan_in = dw->weights.size(0), fan_out = dw->weights.size(0) * dw->weights.size(2);
      const double a = std::sqrt(3.0) * std::sqrt(2.0 / (fan_in + fan_out));
      dw->weights.uniform_(-a, a, gen);
    } else if (auto* norm = dynamic_cast<LayerNormImpl*>(m)) {
      norm->weight.fill_(1.0);
      norm->bias.zero_();
    } else if (auto* rpe = dynamic_cast<RpeImpl*>(m)) {
      trunc_normal(rpe->rpe_table, 0.02);
    } else if (auto* pool = dynamic_cast<AdaptivePoolingImpl*>(m)) {
      pool->query.normal_(0.0, 1.0, gen);
    }
  }
  // The mixer's final projections keep PyTorch's default Linear initialisation.
  auto& mixer = *pooling_impl->descriptor_extractor;
  for (auto* lin : {mixer.row_proj.get(), mixer.channel_proj.get()}) {
    const double bound = 1.0 / std::sqrt(static_cast<double>(lin->weight.size(1)));
    lin->weight.uniform_(-bound, bound, gen);
    lin->bias.uniform_(-bound, bound, gen);
  }
}

void HotFormerLocNetImpl::loadStateDict(model::StateDict state) {
  // The inference library's strict match (one set of rules and messages: missing, unexpected, repeated or mis-shaped
  // keys, non-floating-point values), then the float32 values copied into the parameters.
  const NetworkWeights weights = NetworkWeights::fromStateDict(structure, toArrays(state));
  state.clear();
  torch::NoGradGuard no_grad;
  for (auto& p : named_parameters(true))
    p.value().copy_(at::from_blob(const_cast<float*>(weights.get(p.key())), p.value().sizes(), at::kFloat));
}

StateDict stateDictOf(const torch::nn::Module& m, const std::string& prefix) {
  StateDict sd;
  for (const auto& p : m.named_parameters(true)) sd.push_back({prefix + p.key(), p.value().detach().cpu()});
  for (const auto& b : m.named_buffers(true)) sd.push_back({prefix + b.key(), b.value().detach().cpu()});
  return sd;
}

void loadWeightsFiles(HotFormerLocNetImpl& net, const std::vector<std::string>& paths) {
  net.loadStateDict(loadAveragedStateDict(paths, CheckpointEntry::Auto));
}

}  // namespace model
}  // namespace pcl_hfl
