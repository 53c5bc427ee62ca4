// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file inference_network.h The HOTFormerLoc forward without LibTorch (spec §3): the network of a NetworkStructure
 *  run on our kernels (inference_kernels.h) over oneDNN, from float32 weights, in float32 or with bf16 products.
 *
 * Features are (N, C) rows in the octree's (batch, Morton) order. Per-token layers (norms, MLPs, projections) run on
 * real tokens only; only the attention sees windows, where padding is masked exactly as in the official code. The
 * residual branches add straight into the block's own rows, the LayerNorms before the attention and the MLP run
 * block by block: a block keeps no normalized copy of its rows.
 */
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "model/network_structure.h"
#include "model/network_weights.h"
#include "model/octree_context.h"

namespace pcl_hfl {
namespace model {

/** Size target of the large temporaries: the attention's qkv/projection products run in chunks of about
 *  chunkBytes() / 512 rows (at most 2048; default 1 MiB), the differentiable path's logits and gathers (training)
 *  in chunks of about this many bytes. Results do not depend on it; tests use it to exercise the chunked paths on
 *  small inputs. */
void setChunkBytes(std::int64_t bytes);
std::int64_t chunkBytes();

/** An intermediate of the forward, named like the official golden fixtures (e.g. "stem_out"). */
struct Tap {
  std::vector<std::int64_t> shape;
  std::vector<float> values;
};
using Taps = std::map<std::string, Tap>;

/** Row-major float rows (uninitialised on construction). */
class Rows {
 public:
  Rows() = default;
  Rows(std::int64_t rows, std::int64_t cols)
      : data_(rows * cols > 0 ? new float[static_cast<std::size_t>(rows * cols)] : nullptr), rows_(rows), cols_(cols) {}
  float* data() { return data_.get(); }
  const float* data() const { return data_.get(); }
  float* row(std::int64_t r) { return data_.get() + r * cols_; }
  const float* row(std::int64_t r) const { return data_.get() + r * cols_; }
  std::int64_t rows() const { return rows_; }
  std::int64_t cols() const { return cols_; }
  std::int64_t size() const { return rows_ * cols_; }

 private:
  std::unique_ptr<float[]> data_;
  std::int64_t rows_ = 0, cols_ = 0;
};

class InferenceNetwork {
 public:
  InferenceNetwork(NetworkStructure structure, NetworkWeights weights);
  ~InferenceNetwork();
  InferenceNetwork(InferenceNetwork&&) noexcept;
  InferenceNetwork& operator=(InferenceNetwork&&) noexcept;

  /** bf16 matrix products (linear layers and octree convolutions: bf16 weight copies, inputs rounded to bf16,
   *  float32 accumulation; everything else float32) or float32 throughout. */
  void setLowPrecision(bool bf16);

  /** (B, output_dim) descriptors, row-major, L2-normalized if the structure says so. Call inside an
   *  InferenceThreadScope for all threads. \throws ModelError if the context does not fit the structure. */
  std::vector<float> descriptors(const OctreeContext& ctx, Taps* taps = nullptr) const;
  /** Local features of every pyramid level after the HOTFormer stage (finest first). */
  std::vector<Rows> localFeatures(const OctreeContext& ctx, Taps* taps = nullptr) const;

  const NetworkStructure& structure() const;
  const NetworkWeights& weights() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace model
}  // namespace pcl_hfl
