// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file network_structure.h The HOTFormerLoc network written once: its blocks, their sizes and the names and shapes
 *  of their weights in the official state_dict (spec §3, §4), derived from a ModelConfig.
 *
 * Two executors are built from it: the inference forward of this library (inference_network.h, our kernels) and the
 * autograd modules of the training library (training/network.h, LibTorch), whose parameters are registered from
 * the same specs; a test holds their parameter lists and forwards equal.
 */
#include <cstdint>
#include <string>
#include <vector>

#include <pcl_hfl/model/model_config.h>

namespace pcl_hfl {
namespace model {

/** How a weight is drawn for a network that loads no weights (the official schemes, spec §5.7). */
enum class Init {
  kTruncNormal002,  ///< N(0, 0.02) clipped to [-2, 2] (timm's trunc_normal_): linear weights, RPE tables
  kZeros,
  kOnes,
  kXavierConv,      ///< ocnn's Xavier-uniform over (k, Cin, Cout): fan_in k*Cin, fan_out k*Cout
  kXavierDepthwise, ///< the depth-wise (27, 1, C) weights: fan_in 27, fan_out 27*C
  kNormal,          ///< N(0, 1): the attention-pooling queries
  kDefaultLinear,   ///< PyTorch's default Linear: U(-1/sqrt(in), 1/sqrt(in)) for weight and bias
};

/** One weight of the state dict. */
struct ParameterSpec {
  std::string name;
  std::vector<std::int64_t> shape;
  Init init = Init::kZeros;
  std::int64_t numel() const;
};

struct LinearSpec {
  std::string name;  ///< prefix: name.weight (out, in), name.bias (out)
  int in = 0, out = 0;
  bool default_init = false;  ///< PyTorch's default initialisation instead of trunc_normal(0.02) + zero bias
};
struct LayerNormSpec {
  std::string name;  ///< name.weight, name.bias (dim)
  int dim = 0;
};
/** ocnn OctreeConv: name.weights (kdim, in, out) [+ name.bias (out)]. */
struct ConvSpec {
  std::string name;
  int kdim = 0, in = 0, out = 0;
  bool bias = false;
};
/** Depth-wise 3x3x3 octree conv: name.weights (27, 1, channels). */
struct DepthwiseSpec {
  std::string name;
  int channels = 0;
};
/** OctreeConv + LayerNorm [+ ReLU]; kdim 27 on one depth (neighbours), 8 from the finer depth (children). */
struct ConvNormSpec {
  std::string name;
  ConvSpec conv;
  LayerNormSpec norm;
  bool relu = false;
};
/** Conditional positional encoding: LayerNorm(DWConv(x)). */
struct CpeSpec {
  std::string name;
  DepthwiseSpec conv;
  LayerNormSpec norm;
};
/** fc2(GELU(fc1(x))). */
struct MlpSpec {
  std::string name;
  LinearSpec fc1, fc2;
};
/** Windowed attention with relative position bias (`OctreeAttention`); or, without RPE, the relay tokens' plain
 *  self-attention (`RTAttention`, rpe_rows 0). */
struct AttentionSpec {
  std::string name;
  LinearSpec qkv, proj;
  int heads = 0;
  int patch = 0, dilation = 1;
  std::string rpe_table;  ///< name of the (rpe_rows, heads) table, empty without RPE
  int rpe_rows = 0;       ///< 3 * (2 * rpeBound(patch, dilation) + 1)
};
/** An OctFormer block (CPE, attention over windows of one dilation, MLP) or an H-OSA block (the same over windows
 *  with their relay token in front, dilation 1). */
struct AttentionBlockSpec {
  std::string name;
  LayerNormSpec norm1;
  AttentionSpec attention;
  LayerNormSpec norm2;
  MlpSpec mlp;
  CpeSpec cpe;
  int dilation = 1;
};
/** RTSA: attention over the relay tokens of each cloud, all levels. */
struct RtsaBlockSpec {
  std::string name;
  LayerNormSpec norm1;
  AttentionSpec attention;  ///< no RPE
  LayerNormSpec norm2;
  MlpSpec mlp;
};
/** Learnable-query attention pooling of one pyramid level: name.query (k, dim). */
struct PoolingSpec {
  std::string query;
  int k = 0, dim = 0;
};
/** One residual layer of the token mixer: nn.Sequential(LayerNorm, Linear, GELU, Linear), indices 0, 1, 3. */
struct MixerLayerSpec {
  LayerNormSpec norm;
  LinearSpec fc1, fc2;
};
struct MixerSpec {
  std::string name;
  std::vector<MixerLayerSpec> layers;
  LinearSpec row_proj;      ///< over the channels: feature_size -> output_dim / out_tokens
  LinearSpec channel_proj;  ///< over the tokens: sum of k -> out_tokens
  int tokens = 0, out_tokens = 0;
};

struct NetworkStructure {
  // backbone.backbone.patch_embed: two convs with a stride-2 downsample after each, then proj
  std::vector<ConvNormSpec> stem_convs, stem_downsamples;
  ConvNormSpec stem_proj;
  int stage_depth = 0;  ///< where the stem leaves the OctFormer stage
  std::vector<AttentionBlockSpec> octformer_blocks;  ///< alternating dilation 1 and the config's
  ConvNormSpec octformer_downsample;  ///< channels[0] -> channels[1], with bias, no ReLU
  std::vector<int> level_depths;      ///< pyramid levels, finest first
  /** hosa_blocks[level][i]; rtsa_blocks[i] runs before the H-OSA blocks i of every level. */
  std::vector<std::vector<AttentionBlockSpec>> hosa_blocks;
  std::vector<RtsaBlockSpec> rtsa_blocks;
  bool adape = false;      ///< relay tokens get ADaPE's offset (else their mean is over CPE features)
  MlpSpec rt_adape;        ///< 9 -> C -> C (adape)
  CpeSpec relay_tokeniser; ///< (!adape)
  std::vector<ConvNormSpec> level_downsamples;  ///< level j -> j+1, with bias, no ReLU
  std::vector<PoolingSpec> pools;
  MixerSpec mixer;
  bool normalize_embeddings = false;
  int output_dim = 0;

  /** Every weight in the official state_dict order (module registration order, spec §4). */
  std::vector<ParameterSpec> parameters() const;
};

/** RPE clamp bound of the official code: int(0.8 * K * sqrt(dilation)). */
int rpeBound(int patch_size, int dilation);

/** The structure of \p config. \throws ModelError if the config is invalid. */
NetworkStructure describeNetwork(const ModelConfig& config);

}  // namespace model
}  // namespace pcl_hfl
