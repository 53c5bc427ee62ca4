// SPDX-License-Identifier: BSD-3-Clause
#include "training/gather.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include <torch/autograd.h>

#include "model/inference_kernels.h"

namespace pcl_hfl {
namespace model {
namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

/** Rows of \p x by \p index (index == rows: a zero row). \p Cols > 0 is the width known at compile time: the copies
 *  of the compact models' short rows (16-64 floats) become inlined moves instead of a memcpy call per row. */
template <std::int64_t Cols, typename Index>
void copyRowsOf(const float* x, std::int64_t rows, std::int64_t cols, const Index* index, std::int64_t n, float* out) {
  const std::int64_t c = Cols > 0 ? Cols : cols;
  const std::size_t bytes = static_cast<std::size_t>(c) * sizeof(float);
  for (std::int64_t i = 0; i < n; ++i) {
    const std::int64_t r = index[i];
    TORCH_CHECK(r >= 0 && r <= rows, "gatherRows: index ", r, " out of range for ", rows, " rows");
    if (r == rows)
      std::memset(out + i * c, 0, bytes);
    else
      std::memcpy(out + i * c, x + r * c, bytes);
  }
}

template <typename Index>
void copyRows(const float* x, std::int64_t rows, std::int64_t cols, const Index* index, std::int64_t n, float* out) {
  switch (cols) {
    case 16: return copyRowsOf<16>(x, rows, cols, index, n, out);
    case 32: return copyRowsOf<32>(x, rows, cols, index, n, out);
    case 64: return copyRowsOf<64>(x, rows, cols, index, n, out);
    default: return copyRowsOf<0>(x, rows, cols, index, n, out);
  }
}

template <typename Index>
void addRows(const float* g, std::int64_t rows, std::int64_t cols, const Index* index, std::int64_t n, float* dx) {
  for (std::int64_t i = 0; i < n; ++i) {
    const std::int64_t r = index[i];
    if (r == rows) continue;
    float* d = dx + r * cols;
    const float* s = g + i * cols;
    for (std::int64_t c = 0; c < cols; ++c) d[c] += s[c];
  }
}

struct GatherRows : torch::autograd::Function<GatherRows> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& x, const at::Tensor& index) {
    const auto xc = x.contiguous();
    const std::int64_t rows = xc.size(0), cols = xc.size(1), n = index.numel();
    auto out = at::empty({n, cols}, xc.options());
    AT_DISPATCH_INDEX_TYPES(index.scalar_type(), "gatherRows", [&] {
      copyRows(xc.data_ptr<float>(), rows, cols, index.data_ptr<index_t>(), n, out.data_ptr<float>());
    });
    ctx->save_for_backward({index});
    ctx->saved_data["rows"] = rows;
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad) {
    const auto index = ctx->get_saved_variables()[0];
    const std::int64_t rows = ctx->saved_data["rows"].toInt();
    const auto g = grad[0].contiguous();
    auto dx = at::zeros({rows, g.size(1)}, g.options());
    AT_DISPATCH_INDEX_TYPES(index.scalar_type(), "gatherRows backward", [&] {
      addRows(g.data_ptr<float>(), rows, g.size(1), index.data_ptr<index_t>(), index.numel(), dx.data_ptr<float>());
    });
    return {dx, at::Tensor()};
  }
};

/** out (M, N) = a (M, K) @ b (K, N), or with \p accumulate out += that, by oneDNN (model::gemm, \p bf16: over
 *  bf16-rounded operands); a and b row-major or transposed views of row-major storage (others are copied), out
 *  with unit column stride. */
void productInto(const at::Tensor& a, const at::Tensor& b, at::Tensor& out, bool accumulate, bool bf16) {
  struct Operand {
    at::Tensor storage;
    bool transposed;
    std::int64_t ld;
  };
  auto operand = [](const at::Tensor& t) {
    if (t.stride(1) == 1 && t.stride(0) >= std::max<std::int64_t>(1, t.size(1))) return Operand{t, false, t.stride(0)};
    if (t.stride(0) == 1 && t.stride(1) >= std::max<std::int64_t>(1, t.size(0))) return Operand{t, true, t.stride(1)};
    const auto c = t.contiguous();
    return Operand{c, false, std::max<std::int64_t>(1, c.size(1))};
  };
  const Operand x = operand(a), y = operand(b);
  TORCH_CHECK(out.stride(1) == 1 && out.size(0) == a.size(0) && out.size(1) == b.size(1) && a.size(1) == b.size(0),
              "productInto: shapes");
  gemm(x.transposed, y.transposed, a.size(0), b.size(1), a.size(1), x.storage.data_ptr<float>(), x.ld,
       y.storage.data_ptr<float>(), y.ld, out.data_ptr<float>(), std::max<std::int64_t>(1, out.stride(0)), accumulate,
       bf16);
}

at::Tensor productOf(const at::Tensor& a, const at::Tensor& b, bool bf16) {
  auto out = at::empty({a.size(0), b.size(1)}, a.options());
  productInto(a, b, out, false, bf16);
  return out;
}

struct LinearProduct : torch::autograd::Function<LinearProduct> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& x, const at::Tensor& w, const at::Tensor& bias,
                            bool bf16) {
    const auto x2 = x.reshape({-1, x.size(-1)}).contiguous();
    auto out = at::empty({x2.size(0), w.size(0)}, x.options());
    const bool has_bias = bias.numel() > 0;
    if (has_bias) out.copy_(bias.expand_as(out));
    productInto(x2, w.t(), out, has_bias, bf16);
    ctx->save_for_backward({x2, w});
    ctx->saved_data["bias"] = has_bias;
    ctx->saved_data["bf16"] = bf16;
    ctx->saved_data["shape"] = x.sizes().vec();
    auto shape = x.sizes().vec();
    shape.back() = w.size(0);
    return out.view(shape);
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad) {
    const auto saved = ctx->get_saved_variables();
    const auto &x2 = saved[0], &w = saved[1];
    const bool bf16 = ctx->saved_data["bf16"].toBool();
    const auto g = grad[0].reshape({-1, w.size(0)}).contiguous();
    const auto dx = productOf(g, w, bf16).view(ctx->saved_data["shape"].toIntVector());
    const auto dw = productOf(g.t(), x2, bf16);
    const auto db = ctx->saved_data["bias"].toBool() ? g.sum(0) : at::Tensor();
    return {dx, dw, db, at::Tensor()};
  }
};

struct OctreeConvolution : torch::autograd::Function<OctreeConvolution> {
  /** Rows [first, first + n) of the gathered (rows, kdim * Cin) matrix. */
  static at::Tensor gathered(const at::Tensor& x, const at::Tensor& idx, std::int64_t first, std::int64_t n) {
    const std::int64_t kdim = idx.size(1), C = x.size(1);
    auto g = at::empty({n, kdim * C}, x.options());
    copyRows(x.data_ptr<float>(), x.size(0), C, idx.data_ptr<std::int32_t>() + first * kdim, n * kdim,
             g.data_ptr<float>());
    return g;
  }

  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& x, const at::Tensor& idx, const at::Tensor& w,
                            const at::Tensor& bias, std::int64_t chunk, bool bf16) {
    const auto xc = x.contiguous();
    const auto ic = idx.contiguous();
    const std::int64_t rows = ic.size(0);
    auto out = at::empty({rows, w.size(1)}, xc.options());
    for (std::int64_t s = 0; s < rows; s += chunk) {
      const std::int64_t n = std::min(chunk, rows - s);
      auto o = out.narrow(0, s, n);
      const auto g = gathered(xc, ic, s, n);
      if (bias.numel() > 0) o.copy_(bias.expand_as(o));
      productInto(g, w, o, bias.numel() > 0, bf16);
    }
    ctx->save_for_backward({xc, ic, w});
    ctx->saved_data["bias"] = bias.numel() > 0;
    ctx->saved_data["chunk"] = chunk;
    ctx->saved_data["bf16"] = bf16;
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad) {
    const auto saved = ctx->get_saved_variables();
    const auto &x = saved[0], &idx = saved[1], &w = saved[2];
    const std::int64_t chunk = ctx->saved_data["chunk"].toInt(), rows = idx.size(0), kdim = idx.size(1);
    const std::int64_t C = x.size(1);
    const bool bf16 = ctx->saved_data["bf16"].toBool();
    const auto g = grad[0].contiguous();
    auto dx = at::zeros_like(x);
    auto dw = at::zeros_like(w);
    const auto wt = w.t();
    for (std::int64_t s = 0; s < rows; s += chunk) {
      const std::int64_t n = std::min(chunk, rows - s);
      const auto gc = g.narrow(0, s, n);
      productInto(gathered(x, idx, s, n).t(), gc, dw, true, bf16);
      const auto dg = productOf(gc, wt, bf16);
      addRows(dg.data_ptr<float>(), x.size(0), C, idx.data_ptr<std::int32_t>() + s * kdim, n * kdim,
              dx.data_ptr<float>());
    }
    const auto db = ctx->saved_data["bias"].toBool() ? g.sum(0) : at::Tensor();
    return {dx, at::Tensor(), dw, db, at::Tensor(), at::Tensor()};
  }
};

struct DepthwiseConvolution : torch::autograd::Function<DepthwiseConvolution> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& x, const at::Tensor& neighbours,
                            const at::Tensor& weights) {
    const auto xc = x.contiguous();
    const auto nb = neighbours.contiguous();
    const auto w = weights.contiguous();
    auto out = at::empty_like(xc);
    depthwiseConv(xc.data_ptr<float>(), xc.size(0), xc.size(1), nb.data_ptr<std::int32_t>(), w.data_ptr<float>(),
                  out.data_ptr<float>());
    ctx->save_for_backward({xc, nb, w});
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad) {
    const auto saved = ctx->get_saved_variables();
    const auto &x = saved[0], &nb = saved[1], &w = saved[2];
    const auto g = grad[0].contiguous();
    const std::int64_t N = x.size(0), C = x.size(1);
    auto dx = at::zeros_like(x);
    auto dw = at::zeros_like(w);
    const float *xv = x.data_ptr<float>(), *wv = w.data_ptr<float>(), *gv = g.data_ptr<float>();
    const std::int32_t* idx = nb.data_ptr<std::int32_t>();
    float *dxv = dx.data_ptr<float>(), *dwv = dw.data_ptr<float>();
    for (std::int64_t n = 0; n < N; ++n) {
      const float* gn = gv + n * C;
      for (int k = 0; k < 27; ++k) {
        const std::int64_t j = idx[n * 27 + k];
        if (j >= N) continue;  // missing neighbour
        const float *xj = xv + j * C, *wk = wv + k * C;
        float *dxj = dxv + j * C, *dwk = dwv + k * C;
        for (std::int64_t c = 0; c < C; ++c) {
          dxj[c] += gn[c] * wk[c];
          dwk[c] += gn[c] * xj[c];
        }
      }
    }
    return {dx, at::Tensor(), dw};
  }
};

/** Visits the three table rows of every (window, i, j) pair; relay pairs have none. */
template <typename Visit>
void forEachPair(const std::int64_t* xyz, std::int64_t count, std::int64_t T, std::int64_t bound, bool relay,
                 Visit&& visit) {
  const std::int64_t R = 2 * bound + 1;
  for (std::int64_t w = 0; w < count; ++w) {
    const std::int64_t* p = xyz + w * T * 3;
    for (std::int64_t i = 0; i < T; ++i)
      for (std::int64_t j = 0; j < T; ++j) {
        if (relay && (i == 0 || j == 0)) continue;
        std::int64_t r[3];
        for (int a = 0; a < 3; ++a)
          r[a] = a * R + std::clamp(p[i * 3 + a] - p[j * 3 + a], -bound, bound) + bound;
        visit(w, i, j, r);
      }
  }
}

/** LayerNorm's gradients over rows [0, rows) of (rows, C): with xh = (x - mean) * rstd and gw = g * weight,
 *  dx = rstd * (gw - mean(gw) - xh * mean(gw * xh)); dweight += sum g * xh, dbias += sum g. The statistics are
 *  recomputed as the forward computed them. */
PCL_HFL_CLONES
void layerNormBackwardRows(const float* __restrict x, const float* __restrict g, const float* __restrict w,
                           std::int64_t rows, std::int64_t C, float eps, float* __restrict dx, float* __restrict dw,
                           float* __restrict db, std::vector<float>& xh) {
  xh.resize(static_cast<std::size_t>(C));
  const float inv_c = 1.0f / static_cast<float>(C);
  for (std::int64_t r = 0; r < rows; ++r) {
    const float* __restrict xr = x + r * C;
    const float* __restrict gr = g + r * C;
    float sum = 0.0f;
#pragma omp simd reduction(+ : sum)
    for (std::int64_t c = 0; c < C; ++c) sum += xr[c];
    const float mean = sum * inv_c;
    float var = 0.0f;
#pragma omp simd reduction(+ : var)
    for (std::int64_t c = 0; c < C; ++c) var += (xr[c] - mean) * (xr[c] - mean);
    const float rstd = 1.0f / std::sqrt(var * inv_c + eps);
    float a = 0.0f, b = 0.0f;
    float* __restrict h = xh.data();
#pragma omp simd reduction(+ : a, b)
    for (std::int64_t c = 0; c < C; ++c) {
      h[c] = (xr[c] - mean) * rstd;
      const float gw = gr[c] * w[c];
      a += gw;
      b += gw * h[c];
      dw[c] += gr[c] * h[c];
      db[c] += gr[c];
    }
    a *= inv_c;
    b *= inv_c;
    float* __restrict dxr = dx + r * C;
#pragma omp simd
    for (std::int64_t c = 0; c < C; ++c) dxr[c] = rstd * (gr[c] * w[c] - a - h[c] * b);
  }
}

/** skip + LayerNorm(x) over rows (skip: an empty tensor for none). */
struct LayerNormRows : torch::autograd::Function<LayerNormRows> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& x, const at::Tensor& weight,
                            const at::Tensor& bias, const at::Tensor& skip, double eps) {
    const auto xc = x.contiguous();
    const auto w = weight.contiguous();
    const auto b = bias.contiguous();
    const auto sk = skip.contiguous();
    const std::int64_t C = w.size(0), rows = xc.numel() / C;
    auto out = at::empty_like(xc);
    layerNorm(xc.data_ptr<float>(), rows, C, w.data_ptr<float>(), b.data_ptr<float>(), static_cast<float>(eps),
              sk.numel() ? sk.data_ptr<float>() : nullptr, out.data_ptr<float>());
    ctx->save_for_backward({xc, w});
    ctx->saved_data["eps"] = eps;
    ctx->saved_data["skip"] = sk.numel() > 0;
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad) {
    const auto saved = ctx->get_saved_variables();
    const auto &x = saved[0], &w = saved[1];
    const auto g = grad[0].contiguous();
    const std::int64_t C = w.size(0), rows = x.numel() / C;
    auto dx = at::empty_like(x);
    auto dw = at::zeros_like(w);
    auto db = at::zeros_like(w);
    std::vector<float> xh;
    layerNormBackwardRows(x.data_ptr<float>(), g.data_ptr<float>(), w.data_ptr<float>(), rows, C,
                          static_cast<float>(ctx->saved_data["eps"].toDouble()), dx.data_ptr<float>(),
                          dw.data_ptr<float>(), db.data_ptr<float>(), xh);
    return {dx, dw, db, ctx->saved_data["skip"].toBool() ? grad[0] : at::Tensor(), at::Tensor()};
  }
};

/** Gradients of one window's attention (all heads) from its softmax probabilities: with S = (scale q) k^T + bias,
 *  P = softmax(S), O = P v and G = dL/dO: dV = P^T G, dS = P * (G v^T - rowsum(P * G v^T)), dQ = scale dS K,
 *  dK = scale dS^T Q, and dS is the bias's gradient. Transposed (d, T) copies make every inner loop run along T.
 *  \param qkv (T, 3C) \param probs (H, T, T) \param g (T, C) \param dqkv (T, 3C) written \param ds (H, T, T)
 *  written \param scratch resized as needed. */
PCL_HFL_CLONES
void attentionWindowBackward(const float* __restrict qkv, const float* __restrict probs, const float* __restrict g,
                             std::int64_t T, std::int64_t C, std::int64_t H, float scale, float* __restrict dqkv,
                             float* __restrict ds, std::vector<float>& scratch) {
  const std::int64_t d = C / H;
  scratch.resize(static_cast<std::size_t>(7 * d * T + 2 * T * T));  // every part is written before it is read
  float *qt = scratch.data(), *kt = qt + d * T, *vt = kt + d * T, *gt = vt + d * T;
  float *dqt = gt + d * T, *dkt = dqt + d * T, *dvt = dkt + d * T, *dp = dvt + d * T, *dst = dp + T * T;
  for (std::int64_t h = 0; h < H; ++h) {
    for (std::int64_t i = 0; i < T; ++i)
      for (std::int64_t c = 0; c < d; ++c) {
        const float* row = qkv + i * 3 * C + h * d + c;
        qt[c * T + i] = row[0];
        kt[c * T + i] = row[C];
        vt[c * T + i] = row[2 * C];
        gt[c * T + i] = g[i * C + h * d + c];
      }
    std::fill(dqt, dqt + 3 * d * T, 0.0f);  // dqt, dkt, dvt
    const float* p = probs + h * T * T;
    float* dsh = ds + h * T * T;
    for (std::int64_t i = 0; i < T; ++i) {
      float* __restrict dpi = dp + i * T;
      std::fill(dpi, dpi + T, 0.0f);
      for (std::int64_t c = 0; c < d; ++c) {
        const float gi = gt[c * T + i];
        const float* __restrict v = vt + c * T;
        float* __restrict dv = dvt + c * T;
        const float* __restrict pi = p + i * T;
#pragma omp simd
        for (std::int64_t j = 0; j < T; ++j) {
          dpi[j] += gi * v[j];
          dv[j] += gi * pi[j];
        }
      }
      const float* __restrict pi = p + i * T;
      float r = 0.0f;
#pragma omp simd reduction(+ : r)
      for (std::int64_t j = 0; j < T; ++j) r += pi[j] * dpi[j];
      float* __restrict dsi = dsh + i * T;
#pragma omp simd
      for (std::int64_t j = 0; j < T; ++j) dsi[j] = pi[j] * (dpi[j] - r);
      for (std::int64_t j = 0; j < T; ++j) dst[j * T + i] = dsi[j];
    }
    for (std::int64_t c = 0; c < d; ++c) {
      float* __restrict dk = dkt + c * T;
      float* __restrict dq = dqt + c * T;
      for (std::int64_t i = 0; i < T; ++i) {
        const float qi = scale * qt[c * T + i], ki = scale * kt[c * T + i];
        const float* __restrict dsi = dsh + i * T;   // row i of dS: dK_j += dS_ij q_i
        const float* __restrict dsti = dst + i * T;  // row i of dS^T: dQ_j += dS_ji k_i
#pragma omp simd
        for (std::int64_t j = 0; j < T; ++j) {
          dk[j] += qi * dsi[j];
          dq[j] += ki * dsti[j];
        }
      }
    }
    for (std::int64_t i = 0; i < T; ++i)
      for (std::int64_t c = 0; c < d; ++c) {
        float* row = dqkv + i * 3 * C + h * d + c;
        row[0] = dqt[c * T + i];
        row[C] = dkt[c * T + i];
        row[2 * C] = dvt[c * T + i];
      }
  }
}

/** Non-tensor arguments of OctreeWindowAttention. */
struct WindowAttentionArgs {
  int heads = 0;
  float scale = 1.0f;
  std::int64_t bound = 0;
  bool relay = false;
  std::vector<std::int64_t> mask_of;  ///< window w's row of the masks, or -1; empty: none
};

struct OctreeWindowAttention : torch::autograd::Function<OctreeWindowAttention> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& qkv, const at::Tensor& table,
                            const at::Tensor& xyz, const at::Tensor& masks, const WindowAttentionArgs& args) {
    const auto q = qkv.contiguous();
    const auto t = table.contiguous();
    const auto p = xyz.contiguous();
    const std::int64_t W = q.size(0), T = q.size(1), C = q.size(2) / 3, H = args.heads;
    auto out = at::empty({W, T, C}, q.options());
    auto probs = at::empty({W, H, T, T}, q.options());
    RpeBias rpe;
    rpe.table = t.data_ptr<float>();
    rpe.heads = H;
    rpe.xyz = p.data_ptr<std::int64_t>();
    rpe.rows = t.size(0);
    rpe.bound = args.bound;
    rpe.relay = args.relay;
    windowAttention(q.data_ptr<float>(), W, T, C, args.heads, args.scale, &rpe,
                    masks.numel() ? masks.data_ptr<float>() : nullptr, args.mask_of, out.data_ptr<float>(),
                    probs.data_ptr<float>());
    ctx->save_for_backward({q, probs, p});
    ctx->saved_data["rows"] = t.size(0);
    ctx->saved_data["scale"] = static_cast<double>(args.scale);
    ctx->saved_data["bound"] = args.bound;
    ctx->saved_data["relay"] = args.relay;
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad) {
    const auto saved = ctx->get_saved_variables();
    const auto &q = saved[0], &probs = saved[1], &p = saved[2];
    const auto g = grad[0].contiguous();
    const std::int64_t W = q.size(0), T = q.size(1), C = q.size(2) / 3, H = probs.size(1);
    const auto scale = static_cast<float>(ctx->saved_data["scale"].toDouble());
    auto dqkv = at::empty_like(q);
    auto dtable = at::zeros({ctx->saved_data["rows"].toInt(), H}, q.options());
    const float *qv = q.data_ptr<float>(), *pv = probs.data_ptr<float>(), *gv = g.data_ptr<float>();
    float *dq = dqkv.data_ptr<float>(), *dt = dtable.data_ptr<float>();
    std::vector<float> ds(static_cast<std::size_t>(H * T * T)), scratch;
    const std::int64_t* xyz = p.data_ptr<std::int64_t>();
    const std::int64_t bound = ctx->saved_data["bound"].toInt();
    const bool relay = ctx->saved_data["relay"].toBool();
    for (std::int64_t w = 0; w < W; ++w) {
      attentionWindowBackward(qv + w * T * 3 * C, pv + w * H * T * T, gv + w * T * C, T, C, H, scale,
                              dq + w * T * 3 * C, ds.data(), scratch);
      forEachPair(xyz + w * T * 3, 1, T, bound, relay,
                  [&](std::int64_t, std::int64_t i, std::int64_t j, const std::int64_t* r) {
                    for (std::int64_t h = 0; h < H; ++h) {
                      const float v = ds[static_cast<std::size_t>((h * T + i) * T + j)];
                      dt[r[0] * H + h] += v;
                      dt[r[1] * H + h] += v;
                      dt[r[2] * H + h] += v;
                    }
                  });
    }
    return {dqkv, dtable, at::Tensor(), at::Tensor(), at::Tensor()};
  }
};

}  // namespace

at::Tensor withZeroRow(const at::Tensor& x) { return at::constant_pad_nd(x, {0, 0, 0, 1}); }

at::Tensor gatherRows(const at::Tensor& x, const at::Tensor& index) {
  if (!x.device().is_cpu() || x.scalar_type() != at::kFloat) return withZeroRow(x).index_select(0, index);
  TORCH_CHECK(index.dim() == 1 && (index.scalar_type() == at::kInt || index.scalar_type() == at::kLong),
              "gatherRows: a 1-D int32/int64 index");
  return GatherRows::apply(x, index.contiguous());
}

at::Tensor octreeConvolution(const at::Tensor& x, const at::Tensor& idx, const at::Tensor& weights,
                             const at::Tensor& bias, std::int64_t chunk_rows, bool bf16) {
  TORCH_CHECK(x.device().is_cpu() && x.scalar_type() == at::kFloat && idx.scalar_type() == at::kInt &&
                  idx.dim() == 2 && weights.dim() == 2 && weights.size(0) == idx.size(1) * x.size(1) && chunk_rows > 0,
              "octreeConvolution: float32 CPU rows, an int32 (rows, kdim) table and (kdim * Cin, Cout) weights");
  // An undefined tensor cannot pass through a custom function: no bias travels as an empty one.
  return OctreeConvolution::apply(x, idx, weights, bias.defined() ? bias : at::empty({0}, x.options()), chunk_rows,
                                   bf16);
}

at::Tensor linearProduct(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias, bool bf16) {
  TORCH_CHECK(x.device().is_cpu() && x.scalar_type() == at::kFloat && x.dim() >= 1 && weight.dim() == 2 &&
                  x.size(-1) == weight.size(1),
              "linearProduct: float32 CPU (..., in) rows and (out, in) weights");
  return LinearProduct::apply(x, weight, bias.defined() ? bias : at::empty({0}, x.options()), bf16);
}

at::Tensor depthwiseConvolution(const at::Tensor& x, const at::Tensor& neighbours, const at::Tensor& weights) {
  TORCH_CHECK(x.device().is_cpu() && x.scalar_type() == at::kFloat && neighbours.scalar_type() == at::kInt &&
                  neighbours.size(0) == x.size(0) && neighbours.size(1) == 27 && weights.size(0) == 27 &&
                  weights.size(-1) == x.size(1),
              "depthwiseConvolution: float32 CPU rows, an (N, 27) int32 table and (27, C) weights");
  return DepthwiseConvolution::apply(x, neighbours, weights.reshape({27, x.size(1)}));
}

at::Tensor octreeWindowAttention(const at::Tensor& qkv, int heads, double scale, const at::Tensor& table,
                                 const at::Tensor& xyz, std::int64_t bound, bool relay, const at::Tensor& masks,
                                 std::vector<std::int64_t> mask_of) {
  TORCH_CHECK(qkv.device().is_cpu() && qkv.scalar_type() == at::kFloat && qkv.dim() == 3 && heads > 0 &&
                  qkv.size(2) % (3 * heads) == 0 && table.scalar_type() == at::kFloat && table.dim() == 2 &&
                  table.size(1) == heads && table.size(0) == 3 * (2 * bound + 1) &&
                  xyz.scalar_type() == at::kLong && xyz.dim() == 3 && xyz.size(0) == qkv.size(0) &&
                  xyz.size(1) == qkv.size(1) && xyz.size(2) == 3 &&
                  (mask_of.empty() || static_cast<std::int64_t>(mask_of.size()) == qkv.size(0)),
              "octreeWindowAttention: float32 CPU (W, T, 3C) rows, a (3(2 bound + 1), heads) table, (W, T, 3) "
              "offsets and a mask row per window");
  const std::int64_t mask_rows = masks.defined() ? masks.size(0) : 0;
  for (const std::int64_t r : mask_of)
    TORCH_CHECK(r >= -1 && r < mask_rows, "octreeWindowAttention: mask row ", r, " of ", mask_rows);
  WindowAttentionArgs args;
  args.heads = heads;
  args.scale = static_cast<float>(scale);
  args.bound = bound;
  args.relay = relay;
  args.mask_of = std::move(mask_of);
  const auto m = masks.defined() ? masks.contiguous() : at::empty({0}, qkv.options());
  return OctreeWindowAttention::apply(qkv, table, xyz, m, args);
}

at::Tensor layerNormalization(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias,
                              const at::Tensor& skip, double eps) {
  TORCH_CHECK(x.device().is_cpu() && x.scalar_type() == at::kFloat && x.dim() >= 1 && weight.dim() == 1 &&
                  x.size(-1) == weight.size(0) && bias.sizes() == weight.sizes() &&
                  (!skip.defined() || skip.sizes() == x.sizes()),
              "layerNormalization: float32 CPU rows whose width is the weight's, and a skip of their shape");
  return LayerNormRows::apply(x, weight, bias, skip.defined() ? skip : at::empty({0}, x.options()), eps);
}

}  // namespace model
}  // namespace pcl_hfl
