// SPDX-License-Identifier: BSD-3-Clause
#include "training/gather.h"

#include <algorithm>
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
                            const at::Tensor& bias, std::int64_t chunk) {
    const auto xc = x.contiguous();
    const auto ic = idx.contiguous();
    const std::int64_t rows = ic.size(0);
    auto out = at::empty({rows, w.size(1)}, xc.options());
    for (std::int64_t s = 0; s < rows; s += chunk) {
      const std::int64_t n = std::min(chunk, rows - s);
      auto o = out.narrow(0, s, n);
      const auto g = gathered(xc, ic, s, n);
      if (bias.numel() > 0)
        at::addmm_out(o, bias, g, w);
      else
        at::mm_out(o, g, w);
    }
    ctx->save_for_backward({xc, ic, w});
    ctx->saved_data["bias"] = bias.numel() > 0;
    ctx->saved_data["chunk"] = chunk;
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad) {
    const auto saved = ctx->get_saved_variables();
    const auto &x = saved[0], &idx = saved[1], &w = saved[2];
    const std::int64_t chunk = ctx->saved_data["chunk"].toInt(), rows = idx.size(0), kdim = idx.size(1);
    const std::int64_t C = x.size(1);
    const auto g = grad[0].contiguous();
    auto dx = at::zeros_like(x);
    auto dw = at::zeros_like(w);
    const auto wt = w.t();
    for (std::int64_t s = 0; s < rows; s += chunk) {
      const std::int64_t n = std::min(chunk, rows - s);
      const auto gc = g.narrow(0, s, n);
      dw.addmm_(gathered(x, idx, s, n).t(), gc);
      const auto dg = at::mm(gc, wt).contiguous();
      addRows(dg.data_ptr<float>(), x.size(0), C, idx.data_ptr<std::int32_t>() + s * kdim, n * kdim,
              dx.data_ptr<float>());
    }
    const auto db = ctx->saved_data["bias"].toBool() ? g.sum(0) : at::Tensor();
    return {dx, at::Tensor(), dw, db, at::Tensor()};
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

struct RelativePositionBias : torch::autograd::Function<RelativePositionBias> {
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& table, const at::Tensor& xyz, std::int64_t bound,
                            bool relay) {
    const auto t = table.contiguous();
    const auto p = xyz.contiguous();
    const std::int64_t count = p.size(0), T = p.size(1), H = t.size(1);
    auto out = at::zeros({count, H, T, T}, t.options());
    const float* tv = t.data_ptr<float>();
    float* o = out.data_ptr<float>();
    forEachPair(p.data_ptr<std::int64_t>(), count, T, bound, relay,
                [&](std::int64_t w, std::int64_t i, std::int64_t j, const std::int64_t* r) {
                  for (std::int64_t h = 0; h < H; ++h)
                    o[((w * H + h) * T + i) * T + j] = tv[r[0] * H + h] + tv[r[1] * H + h] + tv[r[2] * H + h];
                });
    ctx->save_for_backward({p});
    ctx->saved_data["rows"] = t.size(0);
    ctx->saved_data["bound"] = bound;
    ctx->saved_data["relay"] = relay;
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad) {
    const auto p = ctx->get_saved_variables()[0];
    const auto g = grad[0].contiguous();
    const std::int64_t count = p.size(0), T = p.size(1), H = g.size(1);
    auto dt = at::zeros({ctx->saved_data["rows"].toInt(), H}, g.options());
    const float* gv = g.data_ptr<float>();
    float* d = dt.data_ptr<float>();
    forEachPair(p.data_ptr<std::int64_t>(), count, T, ctx->saved_data["bound"].toInt(),
                ctx->saved_data["relay"].toBool(),
                [&](std::int64_t w, std::int64_t i, std::int64_t j, const std::int64_t* r) {
                  for (int a = 0; a < 3; ++a)
                    for (std::int64_t h = 0; h < H; ++h) d[r[a] * H + h] += gv[((w * H + h) * T + i) * T + j];
                });
    return {dt, at::Tensor(), at::Tensor(), at::Tensor()};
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
                             const at::Tensor& bias, std::int64_t chunk_rows) {
  TORCH_CHECK(x.device().is_cpu() && x.scalar_type() == at::kFloat && idx.scalar_type() == at::kInt &&
                  idx.dim() == 2 && weights.dim() == 2 && weights.size(0) == idx.size(1) * x.size(1) && chunk_rows > 0,
              "octreeConvolution: float32 CPU rows, an int32 (rows, kdim) table and (kdim * Cin, Cout) weights");
  // An undefined tensor cannot pass through a custom function: no bias travels as an empty one.
  return OctreeConvolution::apply(x, idx, weights, bias.defined() ? bias : at::empty({0}, x.options()), chunk_rows);
}

at::Tensor depthwiseConvolution(const at::Tensor& x, const at::Tensor& neighbours, const at::Tensor& weights) {
  TORCH_CHECK(x.device().is_cpu() && x.scalar_type() == at::kFloat && neighbours.scalar_type() == at::kInt &&
                  neighbours.size(0) == x.size(0) && neighbours.size(1) == 27 && weights.size(0) == 27 &&
                  weights.size(-1) == x.size(1),
              "depthwiseConvolution: float32 CPU rows, an (N, 27) int32 table and (27, C) weights");
  return DepthwiseConvolution::apply(x, neighbours, weights.reshape({27, x.size(1)}));
}

at::Tensor relativePositionBias(const at::Tensor& table, const at::Tensor& xyz, std::int64_t bound, bool relay) {
  TORCH_CHECK(table.device().is_cpu() && table.scalar_type() == at::kFloat && xyz.scalar_type() == at::kLong,
              "relativePositionBias: a float32 CPU table and int64 offsets");
  return RelativePositionBias::apply(table, xyz, bound, relay);
}

}  // namespace model
}  // namespace pcl_hfl
