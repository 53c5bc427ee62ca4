// SPDX-License-Identifier: BSD-3-Clause
#include "model/network_structure.h"

#include <cmath>

namespace pcl_hfl {
namespace model {
namespace {

std::string sub(const std::string& prefix, const std::string& name) { return prefix + "." + name; }

LinearSpec linear(const std::string& name, int in, int out) { return {name, in, out, false}; }
LayerNormSpec layerNorm(const std::string& name, int dim) { return {name, dim}; }

ConvNormSpec convNorm(const std::string& name, int kdim, int in, int out, bool bias, bool relu) {
  return {name, {sub(name, "conv"), kdim, in, out, bias}, layerNorm(sub(name, "norm"), out), relu};
}

CpeSpec cpe(const std::string& name, int dim) {
  return {name, {sub(name, "conv"), dim}, layerNorm(sub(name, "norm"), dim)};
}

MlpSpec mlp(const std::string& name, int in, int hidden, int out) {
  return {name, linear(sub(name, "fc1"), in, hidden), linear(sub(name, "fc2"), hidden, out)};
}

AttentionSpec attention(const std::string& name, int dim, int heads, int patch, int dilation, bool rpe) {
  AttentionSpec a;
  a.name = name;
  a.qkv = linear(sub(name, "qkv"), dim, 3 * dim);
  a.proj = linear(sub(name, "proj"), dim, dim);
  a.heads = heads;
  a.patch = patch;
  a.dilation = dilation;
  if (rpe) {
    a.rpe_table = sub(name, "rpe.rpe_table");
    a.rpe_rows = 3 * (2 * rpeBound(patch, dilation) + 1);
  }
  return a;
}

AttentionBlockSpec attentionBlock(const std::string& name, int dim, int heads, int patch, int dilation) {
  AttentionBlockSpec b;
  b.name = name;
  b.norm1 = layerNorm(sub(name, "norm1"), dim);
  b.attention = attention(sub(name, "attention"), dim, heads, patch, dilation, true);
  b.norm2 = layerNorm(sub(name, "norm2"), dim);
  b.mlp = mlp(sub(name, "mlp"), dim, 4 * dim, dim);
  b.cpe = cpe(sub(name, "cpe"), dim);
  b.dilation = dilation;
  return b;
}

// Parameter lists in module registration order.
using Params = std::vector<ParameterSpec>;
void add(Params& p, const LinearSpec& l) {
  p.push_back({sub(l.name, "weight"), {l.out, l.in}, l.default_init ? Init::kDefaultLinear : Init::kTruncNormal002});
  p.push_back({sub(l.name, "bias"), {l.out}, l.default_init ? Init::kDefaultLinear : Init::kZeros});
}
void add(Params& p, const LayerNormSpec& n) {
  p.push_back({sub(n.name, "weight"), {n.dim}, Init::kOnes});
  p.push_back({sub(n.name, "bias"), {n.dim}, Init::kZeros});
}
void add(Params& p, const ConvNormSpec& c) {
  p.push_back({sub(c.conv.name, "weights"), {c.conv.kdim, c.conv.in, c.conv.out}, Init::kXavierConv});
  if (c.conv.bias) p.push_back({sub(c.conv.name, "bias"), {c.conv.out}, Init::kZeros});
  add(p, c.norm);
}
void add(Params& p, const CpeSpec& c) {
  p.push_back({sub(c.conv.name, "weights"), {27, 1, c.conv.channels}, Init::kXavierDepthwise});
  add(p, c.norm);
}
void add(Params& p, const MlpSpec& m) {
  add(p, m.fc1);
  add(p, m.fc2);
}
void add(Params& p, const AttentionSpec& a) {
  add(p, a.qkv);
  add(p, a.proj);
  if (!a.rpe_table.empty()) p.push_back({a.rpe_table, {a.rpe_rows, a.heads}, Init::kTruncNormal002});
}
void add(Params& p, const AttentionBlockSpec& b) {
  add(p, b.norm1);
  add(p, b.attention);
  add(p, b.norm2);
  add(p, b.mlp);
  add(p, b.cpe);
}
void add(Params& p, const RtsaBlockSpec& b) {
  add(p, b.norm1);
  add(p, b.attention);
  add(p, b.norm2);
  add(p, b.mlp);
}

}  // namespace

int rpeBound(int patch_size, int dilation) {
  return static_cast<int>(0.8 * patch_size * std::sqrt(static_cast<double>(dilation)));
}

std::int64_t ParameterSpec::numel() const {
  std::int64_t n = 1;
  for (auto s : shape) n *= s;
  return n;
}

NetworkStructure describeNetwork(const ModelConfig& input) {
  ModelConfig cfg = input;
  cfg.validate();
  NetworkStructure s;
  const std::string bb = "backbone.backbone";
  // Stem: channel ladder dim/4, dim/2, dim over two stride-2 downsamples (spec §3.1).
  const int dim0 = cfg.channels[0];
  const int c[3] = {dim0 / 4, dim0 / 2, dim0};
  for (int i = 0; i < 2; ++i) {
    s.stem_convs.push_back(convNorm(bb + ".patch_embed.convs." + std::to_string(i), 27, i == 0 ? 3 : c[i], c[i], false, true));
    s.stem_downsamples.push_back(
        convNorm(bb + ".patch_embed.downsamples." + std::to_string(i), 8, c[i], c[i + 1], false, true));
  }
  s.stem_proj = convNorm(bb + ".patch_embed.proj", 27, dim0, dim0, false, true);
  s.stage_depth = cfg.getStageDepth();
  for (int i = 0; i < cfg.num_blocks[0]; ++i)
    s.octformer_blocks.push_back(attentionBlock(bb + ".octf_stage.0.blocks." + std::to_string(i), dim0,
                                                cfg.num_heads[0], cfg.patch_size, i % 2 == 0 ? 1 : cfg.dilation));
  s.octformer_downsample = convNorm(bb + ".downsample.0", 8, dim0, cfg.channels[1], true, false);

  const int dim = cfg.channels[1], heads = cfg.num_heads[1], levels = cfg.num_pyramid_levels;
  const std::string hs = bb + ".hotf_stage";
  for (int j = 0; j < levels; ++j) {
    s.level_depths.push_back(cfg.getPyramidDepth(j));
    std::vector<AttentionBlockSpec> per_level;
    for (int i = 0; i < cfg.num_blocks[1]; ++i)
      per_level.push_back(attentionBlock(hs + ".hosa_blocks." + std::to_string(j) + "." + std::to_string(i), dim,
                                         heads, cfg.patch_size, 1));
    s.hosa_blocks.push_back(std::move(per_level));
  }
  for (int i = 0; i < cfg.num_blocks[1]; ++i) {
    const std::string name = hs + ".rtsa_blocks." + std::to_string(i);
    RtsaBlockSpec b;
    b.name = name;
    b.norm1 = layerNorm(name + ".norm1", dim);
    b.attention = attention(name + ".rt_attention", dim, heads, 0, 1, false);
    b.norm2 = layerNorm(name + ".norm2", dim);
    b.mlp = mlp(name + ".mlp", dim, 4 * dim, dim);
    s.rtsa_blocks.push_back(std::move(b));
  }
  s.adape = cfg.useAdape();
  if (s.adape)
    s.rt_adape = mlp(hs + ".rt_adape.mlp", 9, dim, dim);
  else
    s.relay_tokeniser = cpe(hs + ".relay_tokeniser.cpe", dim);
  for (int j = 0; j + 1 < levels; ++j)
    s.level_downsamples.push_back(convNorm(hs + ".downsamples." + std::to_string(j), 8, dim, dim, true, false));

  const std::string pp = "pooling.pooling";
  int k_sum = 0;
  for (std::size_t j = 0; j < cfg.k_pooled_tokens.size(); ++j) {
    s.pools.push_back({pp + ".attpool." + std::to_string(j) + ".query", cfg.k_pooled_tokens[j], cfg.feature_size});
    k_sum += cfg.k_pooled_tokens[j];
  }
  MixerSpec& m = s.mixer;
  m.name = pp + ".descriptor_extractor";
  m.tokens = k_sum;
  m.out_tokens = k_sum / 4;
  const int f = cfg.feature_size;
  for (int i = 0; i < 4; ++i) {
    const std::string layer = m.name + ".mix." + std::to_string(i) + ".mix.";
    m.layers.push_back({layerNorm(layer + "0", f), linear(layer + "1", f, f), linear(layer + "3", f, f)});
  }
  // The mixer's final projections keep PyTorch's default Linear initialisation.
  m.row_proj = {m.name + ".row_proj", f, cfg.output_dim / m.out_tokens, true};
  m.channel_proj = {m.name + ".channel_proj", k_sum, m.out_tokens, true};
  s.normalize_embeddings = cfg.normalize_embeddings;
  s.output_dim = cfg.output_dim;
  return s;
}

std::vector<ParameterSpec> NetworkStructure::parameters() const {
  Params p;
  for (const auto& c : stem_convs) add(p, c);
  for (const auto& c : stem_downsamples) add(p, c);
  add(p, stem_proj);
  for (const auto& b : octformer_blocks) add(p, b);
  add(p, octformer_downsample);
  for (const auto& level : hosa_blocks)
    for (const auto& b : level) add(p, b);
  for (const auto& b : rtsa_blocks) add(p, b);
  if (adape)
    add(p, rt_adape);
  else
    add(p, relay_tokeniser);
  for (const auto& c : level_downsamples) add(p, c);
  for (const auto& q : pools) p.push_back({q.query, {q.k, q.dim}, Init::kNormal});
  for (const auto& l : mixer.layers) {
    add(p, l.norm);
    add(p, l.fc1);
    add(p, l.fc2);
  }
  add(p, mixer.row_proj);
  add(p, mixer.channel_proj);
  return p;
}

}  // namespace model
}  // namespace pcl_hfl
