// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file network.h The HOTFormerLoc network as LibTorch modules (spec §3), for training: the autograd executor of
 *  the structure of model/network_structure.h, every module built from its spec. Module and parameter names mirror
 *  the official nesting literally, so `named_parameters()` equals the structure's parameter list and the official
 *  state_dict (spec §4; tests hold the two equal, and this forward to the inference forward's).
 *
 * Features are (N, C) rows in the octree's (batch, Morton) order. Per-token layers (norms, MLPs, projections) run
 * on real tokens only; only the attention itself sees windows, where padding is masked exactly as in the official
 * code. Everything is differentiable; without autograd (the trainer's no-grad passes) the attention and the
 * depth-wise convolution run the inference kernels.
 */
#include <functional>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <torch/nn/module.h>
#include <torch/nn/modules/activation.h>
#include <torch/nn/modules/container/modulelist.h>
#include <torch/nn/modules/container/sequential.h>
#include <torch/nn/pimpl.h>

#include <pcl_hfl/model/hotformerloc.h>
#include <pcl_hfl/model/model_config.h>

#include "model/network_structure.h"
#include "training/checkpoint.h"
#include "training/tensor_context.h"

namespace pcl_hfl {
namespace model {

struct RpeBias;  // model/inference_kernels.h

/** Optional sink for intermediate tensors, named like the official golden fixtures (e.g. "stem_out"). The chunk
 *  sizes of the attention and the convolution follow model::setChunkBytes (model/inference_network.h). */
using TensorTaps = std::map<std::string, at::Tensor>;

/** nn.Linear with the official parameter names. Parameters start uninitialised: LibTorch's Linear draws Kaiming
 *  weights at construction, 35 M values (~0.4 s) that initialise() or a state dict overwrite anyway. */
struct LinearImpl : torch::nn::Module {
  explicit LinearImpl(const LinearSpec& spec);
  at::Tensor forward(const at::Tensor& x);
  at::Tensor weight, bias;
  bool bf16_products = false;  ///< HotFormerLocNetImpl::setProductPrecision
};
TORCH_MODULE(Linear);

/** nn.LayerNorm over the last dimension (the official eps 1e-5) with its parameter names. */
struct LayerNormImpl : torch::nn::Module {
  explicit LayerNormImpl(const LayerNormSpec& spec);
  at::Tensor forward(const at::Tensor& x) { return forwardAdd(x, at::Tensor()); }
  /** skip + LayerNorm(x); LayerNorm(x) when \p skip is undefined. */
  at::Tensor forwardAdd(const at::Tensor& x, const at::Tensor& skip);
  at::Tensor weight, bias;
  double eps = 1e-5;
};
TORCH_MODULE(LayerNorm);

/** ocnn OctreeConv: out[n] = sum_k x[idx[n,k]] @ W[k], weights (k, Cin, Cout), optional bias. */
struct OctreeConvImpl : torch::nn::Module {
  explicit OctreeConvImpl(const ConvSpec& spec);
  /** \param idx (N_out, kdim) rows of x; the value x.size(0) means "missing" (contributes 0). */
  at::Tensor forward(const at::Tensor& x, const at::Tensor& idx);
  at::Tensor weights, bias;
  bool bf16_products = false;  ///< HotFormerLocNetImpl::setProductPrecision
};
TORCH_MODULE(OctreeConv);

/** Depth-wise 3x3x3 octree conv, weights (27, 1, C), no bias. */
struct OctreeDWConvImpl : torch::nn::Module {
  explicit OctreeDWConvImpl(const DepthwiseSpec& spec);
  at::Tensor forward(const at::Tensor& x, const TensorDepthTables& dt);
  at::Tensor weights;
};
TORCH_MODULE(OctreeDWConv);

/** OctreeConv + LayerNorm [+ ReLU] (`OctreeConvNormRelu`, and the pyramid downsamples without ReLU). */
struct ConvNormImpl : torch::nn::Module {
  explicit ConvNormImpl(const ConvNormSpec& spec);
  at::Tensor forward(const at::Tensor& x, const at::Tensor& idx);
  OctreeConv conv{nullptr};
  LayerNorm norm{nullptr};
  bool relu;
};
TORCH_MODULE(ConvNorm);

/** Conditional positional encoding: LayerNorm(DWConv(x)), or skip + that. */
struct CpeImpl : torch::nn::Module {
  explicit CpeImpl(const CpeSpec& spec);
  at::Tensor forward(const at::Tensor& x, const TensorDepthTables& dt, const at::Tensor& skip = at::Tensor());
  OctreeDWConv conv{nullptr};
  LayerNorm norm{nullptr};
};
TORCH_MODULE(Cpe);

struct MlpImpl : torch::nn::Module {
  explicit MlpImpl(const MlpSpec& spec);
  /** skip + fc2(gelu(fc1(x))) (no skip when undefined). */
  at::Tensor forward(const at::Tensor& x, const at::Tensor& skip = at::Tensor());
  Linear fc1{nullptr}, fc2{nullptr};
};
TORCH_MODULE(Mlp);

/** Relative position bias table (3R, H), R = 2*bnd+1. */
struct RpeImpl : torch::nn::Module {
  RpeImpl(int rows, int heads);
  /** (count, H, T, T) bias of windows [first, first+count) of a layout; relay rows/columns get 0. */
  at::Tensor forward(const TensorWindowLayout& wl, std::int64_t first, std::int64_t count);
  /** The table as windowAttention reads it, over the layout's windows (valid while \p wl lives). */
  void kernelBias(const TensorWindowLayout& wl, RpeBias& bias) const;
  /** \throws ModelError if the table does not fit the layout's offsets. */
  void check(const TensorWindowLayout& wl) const;
  at::Tensor rpe_table;
};
TORCH_MODULE(Rpe);

/** Windowed multi-head attention with RPE (`OctreeAttention`), on qkv already windowed. */
struct OctreeAttentionImpl : torch::nn::Module {
  explicit OctreeAttentionImpl(const AttentionSpec& spec);
  /** Attention core with mask + RPE, chunk of windows by chunk: `qkv_of(first, n)` gives the (n, T, 3C) qkv of
   *  windows [first, first + n), `emit(first, n, out)` receives their (n, T, C) outputs before proj. Chunks are
   *  whole blocks of `dilation` windows, so the tokens of a chunk are contiguous rows. Windows are independent:
   *  chunking keeps qkv, logits and bias small (they set the inference memory peak otherwise); logits run in
   *  smaller sub-chunks than the qkv/proj GEMMs. */
  void attend(const TensorWindowLayout& wl, const std::function<at::Tensor(std::int64_t, std::int64_t)>& qkv_of,
              const std::function<void(std::int64_t, std::int64_t, const at::Tensor&)>& emit);
  Linear qkv{nullptr}, proj{nullptr};
  Rpe rpe{nullptr};
  int heads;
};
TORCH_MODULE(OctreeAttention);

/** OctFormer block (CPE, windowed attention with RPE, MLP) on the stage depth. */
struct OctFormerBlockImpl : torch::nn::Module {
  explicit OctFormerBlockImpl(const AttentionBlockSpec& spec);
  at::Tensor forward(at::Tensor x, const TensorWindowLayout& wl, const TensorDepthTables& dt);
  /** proj(attention(norm1(x))) over the (dilated) windows. */
  at::Tensor attentionBranch(const at::Tensor& x, const TensorWindowLayout& wl);
  LayerNorm norm1{nullptr};
  OctreeAttention attention{nullptr};
  LayerNorm norm2{nullptr};
  Mlp mlp{nullptr};
  Cpe cpe{nullptr};
  int dilation;
  double drop_path = 0.0;  ///< stochastic-depth rate, used in train mode only (see enableStochasticDepth)
};
TORCH_MODULE(OctFormerBlock);

/** H-OSA: an OctFormer-style block over windows with their relay token in front. Same parameter names. */
struct HosaBlockImpl : torch::nn::Module {
  explicit HosaBlockImpl(const AttentionBlockSpec& spec);
  /** \return (local features (N, C), relay tokens (num_windows, C)). */
  std::pair<at::Tensor, at::Tensor> forward(at::Tensor x, at::Tensor rt, const TensorLevelLayout& ll,
                                            const TensorDepthTables& dt);
  /** (proj of the local tokens' attention output, proj of the relay tokens'). */
  std::pair<at::Tensor, at::Tensor> attentionBranch(const at::Tensor& x, const at::Tensor& rt,
                                                    const TensorWindowLayout& wl);
  LayerNorm norm1{nullptr};
  OctreeAttention attention{nullptr};
  LayerNorm norm2{nullptr};
  Mlp mlp{nullptr};
  Cpe cpe{nullptr};
  double drop_path = 0.0;
};
TORCH_MODULE(HosaBlock);

/** Plain multi-head self-attention over the relay tokens of each cloud (`RTAttention`). */
struct RtAttentionImpl : torch::nn::Module {
  explicit RtAttentionImpl(const AttentionSpec& spec);
  at::Tensor forward(const at::Tensor& x, const at::Tensor& mask);
  Linear qkv{nullptr}, proj{nullptr};
  int heads;
};
TORCH_MODULE(RtAttention);

/** RTSA block over the relay tokens of all levels (rows concatenated level after level). */
struct RtsaBlockImpl : torch::nn::Module {
  explicit RtsaBlockImpl(const RtsaBlockSpec& spec);
  at::Tensor forward(const at::Tensor& rts, const TensorRtsaLayout& rl);
  LayerNorm norm1{nullptr};
  RtAttention rt_attention{nullptr};
  LayerNorm norm2{nullptr};
  Mlp mlp{nullptr};
  double drop_path = 0.0;
};
TORCH_MODULE(RtsaBlock);

/** ADaPE: relay-token offset from the window statistics (9 -> C -> C). */
struct AdapeImpl : torch::nn::Module {
  explicit AdapeImpl(const MlpSpec& spec);
  at::Tensor forward(const at::Tensor& stats) { return mlp->forward(stats); }
  Mlp mlp{nullptr};
};
TORCH_MODULE(Adape);

/** Relay-token CPE used instead of ADaPE (Wild-Places). */
struct RelayTokeniserImpl : torch::nn::Module {
  explicit RelayTokeniserImpl(const CpeSpec& spec);
  Cpe cpe{nullptr};
};
TORCH_MODULE(RelayTokeniser);

struct PatchEmbedImpl : torch::nn::Module {
  explicit PatchEmbedImpl(const NetworkStructure& s);
  at::Tensor forward(const TensorContext& ctx);
  torch::nn::ModuleList convs{nullptr}, downsamples{nullptr};
  ConvNorm proj{nullptr};
  std::vector<ConvNorm> conv_list, down_list;
};
TORCH_MODULE(PatchEmbed);

struct OctFormerStageImpl : torch::nn::Module {
  explicit OctFormerStageImpl(const NetworkStructure& s);
  torch::nn::ModuleList blocks{nullptr};
  std::vector<OctFormerBlock> block_list;
};
TORCH_MODULE(OctFormerStage);

struct HotFormerStageImpl : torch::nn::Module {
  HotFormerStageImpl(const NetworkStructure& s, bool grad_checkpoint);
  /** \param x finest pyramid level features (N, C). \return local features of every level. */
  std::vector<at::Tensor> forward(at::Tensor x, const TensorContext& ctx, TensorTaps* taps);
  torch::nn::ModuleList hosa_blocks{nullptr}, rtsa_blocks{nullptr}, downsamples{nullptr};
  Adape rt_adape{nullptr};
  RelayTokeniser relay_tokeniser{nullptr};
  std::vector<std::vector<HosaBlock>> hosa_list;
  std::vector<RtsaBlock> rtsa_list;
  std::vector<ConvNorm> down_list;
  bool grad_checkpoint;  ///< config's grad_checkpoint: RTSA and H-OSA blocks recompute in backward (train mode)
};
TORCH_MODULE(HotFormerStage);

/** HOTFormerBase: stem, OctFormer stage, downsample, HOTFormer stage. */
struct BackboneImpl : torch::nn::Module {
  BackboneImpl(const NetworkStructure& s, bool grad_checkpoint);
  std::vector<at::Tensor> forward(const TensorContext& ctx, TensorTaps* taps);
  PatchEmbed patch_embed{nullptr};
  torch::nn::ModuleList octf_stage{nullptr}, downsample{nullptr};
  HotFormerStage hotf_stage{nullptr};
  OctFormerStage stage{nullptr};
  ConvNorm down{nullptr};
  bool grad_checkpoint;  ///< config's grad_checkpoint: OctFormer blocks recompute in backward (train mode)
  int stage_depth;       ///< the config's: where the stem leaves the OctFormer stage
};
TORCH_MODULE(Backbone);

/** Learnable-query single-head attention pooling without projections. */
struct AdaptivePoolingImpl : torch::nn::Module {
  explicit AdaptivePoolingImpl(const PoolingSpec& spec);
  at::Tensor forward(const at::Tensor& x, const TensorPoolLayout& pl);
  at::Tensor query;
};
TORCH_MODULE(AdaptivePooling);

struct MixerLayerImpl : torch::nn::Module {
  explicit MixerLayerImpl(const MixerLayerSpec& spec);
  torch::nn::Sequential mix{nullptr};
};
TORCH_MODULE(MixerLayer);

/** Token mixer (`descriptor_extractor`): 4 residual MLPs, token projection, channel projection, flatten. */
struct MixerImpl : torch::nn::Module {
  explicit MixerImpl(const MixerSpec& spec);
  at::Tensor forward(at::Tensor t);
  torch::nn::ModuleList mix{nullptr};
  Linear row_proj{nullptr}, channel_proj{nullptr};
  std::vector<MixerLayer> mix_list;
};
TORCH_MODULE(Mixer);

struct PyramidPoolingImpl : torch::nn::Module {
  explicit PyramidPoolingImpl(const NetworkStructure& s);
  at::Tensor forward(const std::vector<at::Tensor>& feats, const TensorContext& ctx, TensorTaps* taps);
  torch::nn::ModuleList attpool{nullptr};
  Mixer descriptor_extractor{nullptr};
  std::vector<AdaptivePooling> pool_list;
};
TORCH_MODULE(PyramidPooling);

/** The whole model: `backbone.backbone.*` and `pooling.pooling.*`. */
struct HotFormerLocNetImpl : torch::nn::Module {
  explicit HotFormerLocNetImpl(const ModelConfig& cfg);
  /** Local features of every pyramid level (finest first). */
  std::vector<at::Tensor> localFeatures(const TensorContext& ctx, TensorTaps* taps = nullptr);
  /** (B, output_dim) descriptors, L2-normalized if the config says so. */
  at::Tensor forward(const TensorContext& ctx, TensorTaps* taps = nullptr);

  /** Stochastic depth for training (spec §5.7, `OctreeDropPath`): rates linspace(0, config.drop_path, blocks) over
   *  the OctFormer blocks then the HOTFormer iterations (shared by an iteration's RTSA and H-OSA blocks); each
   *  residual branch is dropped per cloud with its rate and rescaled by 1/(1-rate). Only in train mode; off by
   *  default, so inference and gradient checks are deterministic. Random draws use LibTorch's global generator. */
  void enableStochasticDepth(bool on);
  /** Whether a train-mode forward draws random numbers (a block's stochastic-depth rate above 0): only then does
   *  it differ from the inference network's forward over the same weights. */
  bool isStochastic() const;

  /** Precision::kBFloat16: the linear layers and octree convolutions multiply bf16 copies of their inputs and
   *  weights with float32 results, forward and backward (CPU autocast's rule for products; parameters, gradients
   *  and everything else stay float32). For training on CPUs with AVX512-BF16; float32 by default. */
  void setProductPrecision(Precision precision);
  Precision productPrecision() const { return product_precision; }

  /** Deterministic initialisation following the official schemes (spec §5.7), from \p seed. A new network's
   *  parameters are uninitialised until this or loadStateDict() runs. */
  void initialise(std::uint64_t seed);
  /** Strict load: every parameter must be present with its shape, and no other key may exist.
   *  \throws ModelError naming the first offending key. */
  void loadStateDict(model::StateDict state);

  ModelConfig config;
  NetworkStructure structure;
  Backbone backbone_impl{nullptr};
  PyramidPooling pooling_impl{nullptr};

 private:
  Precision product_precision = Precision::kFloat32;
};
TORCH_MODULE(HotFormerLocNet);

/** Parameters then buffers of \p m in walk order (the official state_dict order), on the CPU, keys prefixed. */
StateDict stateDictOf(const torch::nn::Module& m, const std::string& prefix = "");

/** Strictly load a .pth state dict or a .ckpt training checkpoint ('model_state_dict') into \p net; several files:
 *  their mean (loadAveragedStateDict). \throws IOError, FormatError (file), ModelError (keys/shapes). */
void loadWeightsFiles(HotFormerLocNetImpl& net, const std::vector<std::string>& paths);

}  // namespace model
}  // namespace pcl_hfl
