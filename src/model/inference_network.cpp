// SPDX-License-Identifier: BSD-3-Clause
#include "model/inference_network.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>

#include <pcl_hfl/exceptions.h>

#include "model/inference_kernels.h"

namespace pcl_hfl {
namespace model {
namespace {

std::atomic<std::int64_t> g_chunk_bytes{std::int64_t(1) << 20};

// ------------------------------------------------------------------------------------------------ layers

/** The right-hand side of a product with its bf16 copy in bf16 mode. */
struct Product {
  ProductWeights fp32;
  std::vector<std::uint16_t> bf16_values;
  ProductWeights get(bool bf16) const {
    if (!bf16) return fp32;
    ProductWeights w = fp32;
    w.data = bf16_values.data();
    w.bf16 = true;
    return w;
  }
  void setLowPrecision(bool bf16) {
    if (!bf16) {
      std::vector<std::uint16_t>().swap(bf16_values);
      return;
    }
    bf16_values.resize(static_cast<std::size_t>(fp32.K * fp32.N));
    toBf16(static_cast<const float*>(fp32.data), fp32.K * fp32.N, bf16_values.data());
  }
};

struct Linear {
  Product w;
  const float* bias = nullptr;
  std::int64_t in = 0, out = 0;
};

struct Norm {
  const float* weight = nullptr;
  const float* bias = nullptr;
  std::int64_t dim = 0;
  RowNorm rowNorm() const { return {weight, bias, 1e-5f}; }
};

struct ConvNorm {
  Product w;
  const float* bias = nullptr;
  std::int64_t kdim = 0, in = 0, out = 0;
  Norm norm;
  bool relu = false;
};

struct Cpe {
  const float* weights = nullptr;  ///< (27, C)
  Norm norm;
};

struct Mlp {
  Linear fc1, fc2;
};

struct Attention {
  Linear qkv, proj;
  int heads = 0;
  const float* rpe_table = nullptr;
  std::int64_t rpe_rows = 0;
};

struct AttentionBlock {
  Norm norm1, norm2;
  Attention attention;
  Mlp mlp;
  Cpe cpe;
  int dilation = 1;
};

struct Pooling {
  const float* query = nullptr;
  std::int64_t k = 0, dim = 0;
};

struct MixerLayer {
  Norm norm;
  Linear fc1, fc2;
};

// ------------------------------------------------------------------------------------------------ building

class Builder {
 public:
  explicit Builder(const NetworkWeights& w) : w_(w) {}
  Linear linear(const LinearSpec& s) const {
    Linear l;
    l.w.fp32 = {w_.get(s.name + ".weight"), false, true, s.in, s.out};
    l.bias = w_.get(s.name + ".bias");
    l.in = s.in;
    l.out = s.out;
    return l;
  }
  Norm norm(const LayerNormSpec& s) const { return {w_.get(s.name + ".weight"), w_.get(s.name + ".bias"), s.dim}; }
  ConvNorm convNorm(const ConvNormSpec& s) const {
    ConvNorm c;
    c.w.fp32 = {w_.get(s.conv.name + ".weights"), false, false, std::int64_t(s.conv.kdim) * s.conv.in, s.conv.out};
    c.bias = s.conv.bias ? w_.get(s.conv.name + ".bias") : nullptr;
    c.kdim = s.conv.kdim;
    c.in = s.conv.in;
    c.out = s.conv.out;
    c.norm = norm(s.norm);
    c.relu = s.relu;
    return c;
  }
  Cpe cpe(const CpeSpec& s) const { return {w_.get(s.conv.name + ".weights"), norm(s.norm)}; }
  Mlp mlp(const MlpSpec& s) const { return {linear(s.fc1), linear(s.fc2)}; }
  Attention attention(const AttentionSpec& s) const {
    Attention a;
    a.qkv = linear(s.qkv);
    a.proj = linear(s.proj);
    a.heads = s.heads;
    if (!s.rpe_table.empty()) {
      a.rpe_table = w_.get(s.rpe_table);
      a.rpe_rows = s.rpe_rows;
    }
    return a;
  }
  AttentionBlock block(const AttentionBlockSpec& s) const {
    return {norm(s.norm1), norm(s.norm2), attention(s.attention), mlp(s.mlp), cpe(s.cpe), s.dilation};
  }

 private:
  const NetworkWeights& w_;
};

// ------------------------------------------------------------------------------------------------ helpers

void tap(Taps* taps, const std::string& name, const float* v, std::vector<std::int64_t> shape) {
  if (!taps) return;
  std::int64_t n = 1;
  for (auto s : shape) n *= s;
  (*taps)[name] = {std::move(shape), std::vector<float>(v, v + n)};
}
void tap(Taps* taps, const std::string& name, const Rows& r) { tap(taps, name, r.data(), {r.rows(), r.cols()}); }

float attentionScale(std::int64_t C, int heads) {
  return static_cast<float>(1.0 / std::sqrt(static_cast<double>(C / heads)));
}

const DepthTables& tablesAt(const OctreeContext& ctx, int depth) {
  const auto it = ctx.tables.find(depth);
  if (it == ctx.tables.end())
    throw ModelError("the octree context has no tables of depth " + std::to_string(depth));
  return it->second;
}

}  // namespace

void setChunkBytes(std::int64_t bytes) { g_chunk_bytes = std::max<std::int64_t>(1, bytes); }
std::int64_t chunkBytes() { return g_chunk_bytes.load(); }

struct InferenceNetwork::Impl {
  NetworkStructure structure;
  NetworkWeights weights;
  bool bf16 = false;

  std::vector<ConvNorm> stem_convs, stem_downsamples;
  ConvNorm stem_proj, octformer_downsample;
  std::vector<AttentionBlock> octformer;
  std::vector<std::vector<AttentionBlock>> hosa;
  struct Rtsa {
    Norm norm1, norm2;
    Attention attention;
    Mlp mlp;
  };
  std::vector<Rtsa> rtsa;
  Mlp adape;
  Cpe relay_tokeniser;
  std::vector<ConvNorm> level_downsamples;
  std::vector<Pooling> pools;
  std::vector<MixerLayer> mixer;
  Linear row_proj, channel_proj;

  Impl(NetworkStructure s, NetworkWeights w) : structure(std::move(s)), weights(std::move(w)) {
    const Builder b(weights);
    for (const auto& c : structure.stem_convs) stem_convs.push_back(b.convNorm(c));
    for (const auto& c : structure.stem_downsamples) stem_downsamples.push_back(b.convNorm(c));
    stem_proj = b.convNorm(structure.stem_proj);
    for (const auto& blk : structure.octformer_blocks) octformer.push_back(b.block(blk));
    octformer_downsample = b.convNorm(structure.octformer_downsample);
    for (const auto& level : structure.hosa_blocks) {
      hosa.emplace_back();
      for (const auto& blk : level) hosa.back().push_back(b.block(blk));
    }
    for (const auto& r : structure.rtsa_blocks)
      rtsa.push_back({b.norm(r.norm1), b.norm(r.norm2), b.attention(r.attention), b.mlp(r.mlp)});
    if (structure.adape)
      adape = b.mlp(structure.rt_adape);
    else
      relay_tokeniser = b.cpe(structure.relay_tokeniser);
    for (const auto& c : structure.level_downsamples) level_downsamples.push_back(b.convNorm(c));
    for (const auto& p : structure.pools) pools.push_back({weights.get(p.query), p.k, p.dim});
    for (const auto& l : structure.mixer.layers) mixer.push_back({b.norm(l.norm), b.linear(l.fc1), b.linear(l.fc2)});
    row_proj = b.linear(structure.mixer.row_proj);
    channel_proj = b.linear(structure.mixer.channel_proj);
  }

  template <typename Fn>
  void forEachProduct(const Fn& fn) {
    auto linear = [&](Linear& l) { fn(l.w); };
    auto mlp = [&](Mlp& m) {
      linear(m.fc1);
      linear(m.fc2);
    };
    auto block = [&](AttentionBlock& blk) {
      linear(blk.attention.qkv);
      linear(blk.attention.proj);
      mlp(blk.mlp);
    };
    for (auto& c : stem_convs) fn(c.w);
    for (auto& c : stem_downsamples) fn(c.w);
    fn(stem_proj.w);
    for (auto& blk : octformer) block(blk);
    fn(octformer_downsample.w);
    for (auto& level : hosa)
      for (auto& blk : level) block(blk);
    for (auto& r : rtsa) {
      linear(r.attention.qkv);
      linear(r.attention.proj);
      mlp(r.mlp);
    }
    if (structure.adape) mlp(adape);
    for (auto& c : level_downsamples) fn(c.w);
    for (auto& l : mixer) {
      linear(l.fc1);
      linear(l.fc2);
    }
    linear(row_proj);
    linear(channel_proj);
  }

  // -------------------------------------------------------------------------------------------- primitives

  /** out = x @ W^T + b over \p rows rows of x (row stride \p ldx); with \p accumulate out += that. */
  void linearInto(const Linear& l, const float* x, std::int64_t ldx, std::int64_t rows, float* out, std::int64_t ldo,
                  bool accumulate) const {
    model::linearInto(x, ldx, rows, l.w.get(bf16), l.bias, out, ldo, accumulate);
  }
  Rows linear(const Linear& l, const float* x, std::int64_t ldx, std::int64_t rows) const {
    Rows out(rows, l.out);
    linearInto(l, x, ldx, rows, out.data(), l.out, false);
    return out;
  }
  Rows layerNorm(const Norm& n, const float* x, std::int64_t rows, const float* skip = nullptr) const {
    Rows out(rows, n.dim);
    model::layerNorm(x, rows, n.dim, n.weight, n.bias, 1e-5f, skip, out.data());
    return out;
  }
  /** out += fc2(GELU(fc1(norm(x)))) into x's own rows. */
  void addNormedMlp(const Mlp& m, const Norm& norm, Rows& x) const {
    mlpInto(x.data(), x.rows(), m.fc1.w.get(bf16), m.fc1.bias, m.fc2.w.get(bf16), m.fc2.bias, x.data(), true,
            norm.rowNorm());
  }
  /** OctreeConv + LayerNorm [+ ReLU]: \p idx (rows, kdim) into x's rows. */
  Rows convNorm(const ConvNorm& c, const Rows& x, const std::vector<std::int32_t>& idx) const {
    if (x.cols() != c.in || idx.size() % static_cast<std::size_t>(c.kdim))
      throw ModelError("octree convolution of " + std::to_string(c.in) + " channels given " +
                       std::to_string(x.cols()) + " (or a table of another width)");
    const std::int64_t rows = static_cast<std::int64_t>(idx.size()) / c.kdim;
    Rows out(rows, c.out);
    octreeConv(x.data(), x.rows(), x.cols(), idx.data(), rows, c.kdim, c.w.get(bf16), c.bias, out.data());
    model::layerNorm(out.data(), rows, c.out, c.norm.weight, c.norm.bias, 1e-5f, nullptr, out.data());
    if (c.relu) {
      float* v = out.data();
      for (std::int64_t i = 0; i < out.size(); ++i) v[i] = std::max(v[i], 0.0f);
    }
    return out;
  }
  /** LayerNorm(DWConv(x)) [+ skip]. */
  Rows cpe(const Cpe& c, const Rows& x, const DepthTables& dt, const float* skip) const {
    if (static_cast<std::int64_t>(dt.neighbours.size()) != x.rows() * 27)
      throw ModelError("the neighbour table does not fit the features of depth " + std::to_string(dt.depth));
    Rows y(x.rows(), x.cols());
    depthwiseConv(x.data(), x.rows(), x.cols(), dt.neighbours.data(), c.weights, y.data());
    model::layerNorm(y.data(), y.rows(), y.cols(), c.norm.weight, c.norm.bias, 1e-5f, skip, y.data());
    return y;
  }

  // -------------------------------------------------------------------------------------------- attention

  /** Windowed attention of \p wl over x's rows, chunk of windows by chunk, the projection added into x's rows
   *  (norm1 chunk by chunk: a chunk's rows are read before they are written). With relay tokens (H-OSA) each
   *  window's relay token \p rt row goes in front and its projected output is returned (num_windows, C). */
  Rows attend(const AttentionBlock& blk, Rows& x, const WindowLayout& wl, const Rows* rt) const {
    const Attention& a = blk.attention;
    const std::int64_t N = x.rows(), C = x.cols(), K = wl.patch, dil = wl.dilation, T = wl.length;
    const std::int64_t nw = wl.num_windows, off = wl.relay ? 1 : 0;
    if (a.rpe_rows != wl.rpe_rows)
      throw ModelError("RPE table of " + std::to_string(a.rpe_rows) + " rows used with a window layout of " +
                       std::to_string(wl.rpe_rows));
    if (wl.num_tokens != N) throw ModelError("a window layout of another depth");
    // ~2048 rows per qkv/proj product at the default chunk size (512-row calls cost ~10% of the forward).
    const std::int64_t gemm_rows = std::min<std::int64_t>(2048, chunkBytes() / 512);
    const std::int64_t outer = (gemm_rows / T + dil) / dil * dil;
    RpeBias bias;
    bias.table = a.rpe_table;
    bias.heads = a.heads;
    bias.xyz = wl.rpe_xyz.data();
    bias.rows = wl.rpe_rows;
    bias.bound = wl.rpe_bound;
    bias.relay = wl.relay;
    const float scale = attentionScale(C, a.heads);
    Rows qkv_rt, rt_out;
    if (rt) {
      const Rows n = layerNorm(blk.norm1, rt->data(), rt->rows());
      qkv_rt = linear(a.qkv, n.data(), C, n.rows());
      rt_out = Rows(nw, C);
    }
    const auto& leaky = wl.leaky;
    auto rowsOf = [&](std::int64_t s, std::int64_t n) { return std::min(n * K, N - s * K); };
    for (std::int64_t s = 0; s < nw; s += outer) {
      const std::int64_t n = std::min(outer, nw - s), rows = rowsOf(s, n);
      // qkv of the chunk's tokens, zero past the last token, then windowed.
      const Rows normed = layerNorm(blk.norm1, x.row(s * K), rows);
      Rows qkv(n * K, 3 * C);
      linearInto(a.qkv, normed.data(), C, rows, qkv.data(), 3 * C, false);
      std::memset(qkv.row(rows), 0, static_cast<std::size_t>((n * K - rows) * 3 * C) * sizeof(float));
      Rows windows(n * T, 3 * C);
      for (std::int64_t w = 0; w < n; ++w) {
        if (rt) std::memcpy(windows.row(w * T), qkv_rt.row(s + w), static_cast<std::size_t>(3 * C) * sizeof(float));
        for (std::int64_t p = 0; p < K; ++p) {
          // dilated windows take every dil-th token of a block of K*dil tokens
          const std::int64_t src = dil == 1 ? w * K + p : (w / dil) * K * dil + p * dil + w % dil;
          std::memcpy(windows.row(w * T + off + p), qkv.row(src), static_cast<std::size_t>(3 * C) * sizeof(float));
        }
      }
      qkv = Rows();
      const auto lo = std::lower_bound(leaky.begin(), leaky.end(), s) - leaky.begin();
      const auto hi = std::lower_bound(leaky.begin(), leaky.end(), s + n) - leaky.begin();
      std::vector<std::int64_t> mask_of(hi > lo ? static_cast<std::size_t>(n) : 0, -1);
      for (auto l = lo; l < hi; ++l) mask_of[static_cast<std::size_t>(leaky[l] - s)] = l;
      RpeBias chunk = bias;
      chunk.xyz += s * T * 3;
      Rows out(n * T, C);
      windowAttention(windows.data(), n, T, C, a.heads, scale, &chunk, wl.leaky_mask.data(), mask_of, out.data());
      windows = Rows();
      // Back to the tokens' order; the projection adds into x's rows.
      Rows tokens(n * K, C);
      for (std::int64_t w = 0; w < n; ++w)
        for (std::int64_t p = 0; p < K; ++p) {
          const std::int64_t dst = dil == 1 ? w * K + p : (w / dil) * K * dil + p * dil + w % dil;
          std::memcpy(tokens.row(dst), out.row(w * T + off + p), static_cast<std::size_t>(C) * sizeof(float));
        }
      linearInto(a.proj, tokens.data(), C, rows, x.row(s * K), C, true);
      if (rt) linearInto(a.proj, out.data(), T * C, n, rt_out.row(s), C, false);
    }
    return rt_out;
  }

  /** OctFormer block: x + CPE(x), + attention over the (dilated) windows, + MLP. */
  Rows octformerBlock(const AttentionBlock& blk, const Rows& in, const WindowLayout& wl, const DepthTables& dt) const {
    Rows x = cpe(blk.cpe, in, dt, in.data());
    attend(blk, x, wl, nullptr);
    addNormedMlp(blk.mlp, blk.norm2, x);
    return x;
  }

  /** H-OSA block on one level: local tokens and relay tokens. */
  void hosaBlock(const AttentionBlock& blk, Rows& x, Rows& rt, const LevelLayout& ll, const DepthTables& dt) const {
    x = cpe(blk.cpe, x, dt, x.data());
    const Rows rt_branch = attend(blk, x, ll.windows, &rt);
    float* r = rt.data();
    const float* b = rt_branch.data();
    for (std::int64_t i = 0; i < rt.size(); ++i) r[i] += b[i];
    addNormedMlp(blk.mlp, blk.norm2, x);
    addNormedMlp(blk.mlp, blk.norm2, rt);
  }

  /** RTSA block over the relay tokens of all levels (rows concatenated level after level). */
  void rtsaBlock(const Rtsa& blk, Rows& rts, const RtsaLayout& rl, int B) const {
    const std::int64_t C = rts.cols(), L = rl.length, total = rts.rows();
    if (static_cast<std::int64_t>(rl.gather.size()) != B * L || static_cast<std::int64_t>(rl.scatter.size()) != total)
      throw ModelError("the relay-token layout does not fit the relay tokens");
    // Per cloud its relay tokens of all levels, zero-padded to L (padding masked by id, as in the official code).
    Rows X(B * L, C);
    for (std::int64_t i = 0; i < B * L; ++i) {
      const std::int64_t src = rl.gather[static_cast<std::size_t>(i)];
      if (src < total)
        std::memcpy(X.row(i), rts.row(src), static_cast<std::size_t>(C) * sizeof(float));
      else
        std::memset(X.row(i), 0, static_cast<std::size_t>(C) * sizeof(float));
    }
    {
      const Rows n = layerNorm(blk.norm1, X.data(), X.rows());
      const Rows qkv = linear(blk.attention.qkv, n.data(), C, n.rows());
      std::vector<std::int64_t> mask_of;
      if (!rl.mask.empty())
        for (std::int64_t b = 0; b < B; ++b) mask_of.push_back(b);
      Rows out(B * L, C);
      windowAttention(qkv.data(), B, L, C, blk.attention.heads, attentionScale(C, blk.attention.heads), nullptr,
                      rl.mask.data(), mask_of, out.data());
      linearInto(blk.attention.proj, out.data(), C, out.rows(), X.data(), C, true);
    }
    addNormedMlp(blk.mlp, blk.norm2, X);
    for (std::int64_t t = 0; t < total; ++t)
      std::memcpy(rts.row(t), X.row(rl.scatter[static_cast<std::size_t>(t)]), static_cast<std::size_t>(C) * sizeof(float));
  }

  // -------------------------------------------------------------------------------------------- stages

  std::vector<Rows> backbone(const OctreeContext& ctx, Taps* taps) const {
    if (ctx.levels.size() != hosa.size() || ctx.depth < 3)
      throw ModelError("the octree context has " + std::to_string(ctx.levels.size()) + " pyramid levels, the network " +
                       std::to_string(hosa.size()));
    // Stem: two convolutions, each followed by a stride-2 downsample, then proj.
    Rows x(static_cast<std::int64_t>(ctx.input_feature.size() / 3), 3);
    std::copy(ctx.input_feature.begin(), ctx.input_feature.end(), x.data());
    for (int i = 0; i < 2; ++i) {
      const int d = ctx.depth - i;
      x = convNorm(stem_convs[i], x, tablesAt(ctx, d).neighbours);
      x = convNorm(stem_downsamples[i], x, tablesAt(ctx, d - 1).children);
    }
    x = convNorm(stem_proj, x, tablesAt(ctx, ctx.depth - 2).neighbours);
    tap(taps, "stem_out", x);
    const DepthTables& stage = tablesAt(ctx, structure.stage_depth);
    for (std::size_t i = 0; i < octformer.size(); ++i) {
      const auto it = ctx.octf_windows.find(octformer[i].dilation);
      if (it == ctx.octf_windows.end()) throw ModelError("the octree context lacks windows of the block's dilation");
      x = octformerBlock(octformer[i], x, it->second, stage);
      tap(taps, "octf_block" + std::to_string(i) + "_out#0", x);
    }
    x = convNorm(octformer_downsample, x, tablesAt(ctx, structure.stage_depth - 1).children);
    tap(taps, "octf_downsample_out", x);
    return hotformer(std::move(x), ctx, taps);
  }

  std::vector<Rows> hotformer(Rows x, const OctreeContext& ctx, Taps* taps) const {
    const std::size_t levels = ctx.levels.size();
    std::vector<Rows> feats(levels), rts(levels);
    feats[0] = std::move(x);
    for (std::size_t j = 0; j < levels; ++j) {
      const LevelLayout& ll = ctx.levels[j];
      const DepthTables& dt = tablesAt(ctx, ll.depth);
      const std::int64_t C = feats[j].cols(), K = ll.windows.patch, nw = ll.windows.num_windows;
      const std::int64_t N = feats[j].rows();
      // Relay token = mean over the window's tokens of its owner cloud; without ADaPE the mean is of CPE features.
      Rows cpe_feats;
      if (!structure.adape) cpe_feats = cpe(relay_tokeniser, feats[j], dt, nullptr);
      const Rows& src = structure.adape ? feats[j] : cpe_feats;
      Rows rt(nw, C);
      for (std::int64_t w = 0; w < nw; ++w) {
        float* o = rt.row(w);
        std::fill(o, o + C, 0.0f);
        for (std::int64_t p = 0; p < K && w * K + p < N; ++p) {
          const float wt = ll.pool_weights[static_cast<std::size_t>(w * K + p)];
          if (wt == 0.0f) continue;
          const float* xr = src.row(w * K + p);
          for (std::int64_t c = 0; c < C; ++c) o[c] += wt * xr[c];
        }
      }
      tap(taps, "relay_token_init_pre_adape_call" + std::to_string(j), rt);
      if (structure.adape) {
        if (static_cast<std::int64_t>(ll.adape_stats.size()) != nw * 9)
          throw ModelError("the octree context lacks the ADaPE window statistics");
        Rows a(nw, C);
        mlpInto(ll.adape_stats.data(), nw, adape.fc1.w.get(bf16), adape.fc1.bias, adape.fc2.w.get(bf16),
                adape.fc2.bias, a.data(), false);
        tap(taps, "adape_out_call" + std::to_string(j), a);
        for (std::int64_t i = 0; i < rt.size(); ++i) rt.data()[i] += a.data()[i];
      }
      rts[j] = std::move(rt);
      if (j + 1 < levels) {
        feats[j + 1] = convNorm(level_downsamples[j], feats[j], tablesAt(ctx, ll.depth - 1).children);
        tap(taps, "pyramid_downsample" + std::to_string(j) + "_out", feats[j + 1]);
      }
    }
    for (std::size_t i = 0; i < rtsa.size(); ++i) {
      std::int64_t total = 0;
      for (const auto& r : rts) total += r.rows();
      const std::int64_t C = rts[0].cols();
      Rows all(total, C);
      std::int64_t at = 0;
      for (const auto& r : rts) {
        if (r.size()) std::memcpy(all.row(at), r.data(), static_cast<std::size_t>(r.size()) * sizeof(float));
        at += r.rows();
      }
      rtsaBlock(rtsa[i], all, ctx.rtsa, ctx.batch_size);
      at = 0;
      for (std::size_t j = 0; j < levels; ++j) {
        if (rts[j].size()) std::memcpy(rts[j].data(), all.row(at), static_cast<std::size_t>(rts[j].size()) * sizeof(float));
        at += rts[j].rows();
        const auto tag = std::to_string(i);
        tap(taps, "rtsa" + tag + "_out[depth" + std::to_string(ctx.levels[j].depth) + "]", rts[j]);
        hosaBlock(hosa[j][i], feats[j], rts[j], ctx.levels[j], tablesAt(ctx, ctx.levels[j].depth));
        const auto name = "hosa_level" + std::to_string(j) + "_block" + tag + "_out#";
        tap(taps, name + "0", feats[j]);
        tap(taps, name + "1", rts[j]);
      }
    }
    return feats;
  }

  /** Learnable-query attention pooling of each cloud's tokens of one level: (B, k, C). */
  Rows pool(const Pooling& p, const Rows& x, const DepthTables& dt) const {
    const std::int64_t C = x.cols(), B = static_cast<std::int64_t>(dt.batch_count.size());
    if (C != p.dim) throw ModelError("attention pooling of " + std::to_string(p.dim) + " channels given " + std::to_string(C));
    Rows out(B * p.k, C);
    const float scale = static_cast<float>(1.0 / std::sqrt(static_cast<double>(C)));
    std::int64_t start = 0;
    for (std::int64_t b = 0; b < B; ++b) {
      const std::int64_t n = dt.batch_count[static_cast<std::size_t>(b)];
      Rows logits(p.k, n);
      productTransposed(p.query, p.k, C, x.row(start), n, scale, logits.data());
      for (std::int64_t q = 0; q < p.k; ++q) {  // softmax over the cloud's tokens (padding has weight 0)
        float* l = logits.row(q);
        const float m = n ? *std::max_element(l, l + n) : 0.0f;
        float sum = 0.0f;
        for (std::int64_t j = 0; j < n; ++j) sum += (l[j] = std::exp(l[j] - m));
        const float inv = 1.0f / sum;
        for (std::int64_t j = 0; j < n; ++j) l[j] *= inv;
      }
      product(logits.data(), p.k, n, x.row(start), C, out.row(b * p.k));
      start += n;
    }
    return out;
  }

  std::vector<float> pooling(const std::vector<Rows>& feats, const OctreeContext& ctx, Taps* taps) const {
    const int B = ctx.batch_size;
    const std::int64_t C = feats[0].cols(), tokens = structure.mixer.tokens, out_tokens = structure.mixer.out_tokens;
    Rows t(B * tokens, C);  // (B, sum k, C): every level's pooled tokens of a cloud
    std::int64_t first = 0;
    for (std::size_t j = 0; j < feats.size(); ++j) {
      const Rows pooled = pool(pools[j], feats[j], tablesAt(ctx, ctx.levels[j].depth));
      tap(taps, "attpool" + std::to_string(j) + "_out", pooled.data(), {B, pools[j].k, C});
      for (int b = 0; b < B; ++b)
        std::memcpy(t.row(b * tokens + first), pooled.row(b * pools[j].k),
                    static_cast<std::size_t>(pools[j].k * C) * sizeof(float));
      first += pools[j].k;
    }
    for (const auto& layer : mixer)  // t + Linear(GELU(Linear(LayerNorm(t))))
      mlpInto(t.data(), t.rows(), layer.fc1.w.get(bf16), layer.fc1.bias, layer.fc2.w.get(bf16), layer.fc2.bias,
              t.data(), true, layer.norm.rowNorm());
    // channel_proj over the token axis: per cloud (C, tokens) -> (C, out_tokens), back to (out_tokens, C).
    Rows tt(B * C, tokens);
    for (int b = 0; b < B; ++b)
      for (std::int64_t k = 0; k < tokens; ++k)
        for (std::int64_t c = 0; c < C; ++c) tt.row(b * C + c)[k] = t.row(b * tokens + k)[c];
    const Rows mixed = linear(channel_proj, tt.data(), tokens, tt.rows());
    Rows u(B * out_tokens, C);
    for (int b = 0; b < B; ++b)
      for (std::int64_t c = 0; c < C; ++c)
        for (std::int64_t o = 0; o < out_tokens; ++o) u.row(b * out_tokens + o)[c] = mixed.row(b * C + c)[o];
    const Rows d = linear(row_proj, u.data(), C, u.rows());  // (B * out_tokens, D / out_tokens): flattened (B, D)
    std::vector<float> out(d.data(), d.data() + d.size());
    const std::int64_t D = structure.output_dim;
    tap(taps, "mixer_out", out.data(), {B, D});
    if (structure.normalize_embeddings)
      for (int b = 0; b < B; ++b) {
        float* v = out.data() + b * D;
        double sq = 0.0;
        for (std::int64_t i = 0; i < D; ++i) sq += static_cast<double>(v[i]) * v[i];
        const float norm = std::max(static_cast<float>(std::sqrt(sq)), 1e-12f);
        for (std::int64_t i = 0; i < D; ++i) v[i] /= norm;
      }
    tap(taps, "descriptor", out.data(), {B, D});
    return out;
  }
};

InferenceNetwork::InferenceNetwork(NetworkStructure structure, NetworkWeights weights)
    : impl_(std::make_unique<Impl>(std::move(structure), std::move(weights))) {}
InferenceNetwork::~InferenceNetwork() = default;
InferenceNetwork::InferenceNetwork(InferenceNetwork&&) noexcept = default;
InferenceNetwork& InferenceNetwork::operator=(InferenceNetwork&&) noexcept = default;

void InferenceNetwork::setLowPrecision(bool bf16) {
  impl_->forEachProduct([bf16](Product& p) { p.setLowPrecision(bf16); });
  impl_->bf16 = bf16;
}

std::vector<float> InferenceNetwork::descriptors(const OctreeContext& ctx, Taps* taps) const {
  return impl_->pooling(impl_->backbone(ctx, taps), ctx, taps);
}

std::vector<Rows> InferenceNetwork::localFeatures(const OctreeContext& ctx, Taps* taps) const {
  return impl_->backbone(ctx, taps);
}

const NetworkStructure& InferenceNetwork::structure() const { return impl_->structure; }
const NetworkWeights& InferenceNetwork::weights() const { return impl_->weights; }

}  // namespace model
}  // namespace pcl_hfl
