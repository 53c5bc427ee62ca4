// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// bfloat16 as uint16 bit patterns: the conversions of the bf16 products (inference_kernels.cpp) and of averaged
// bf16 weights (state_dict.cpp).
#include <cstdint>
#include <cstring>

namespace pcl_hfl {
namespace model {

/** float32 -> bf16, rounding to nearest even (LibTorch's conversion; NaN stays NaN). */
inline std::uint16_t toBf16(float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, sizeof(u));
  const bool nan = (u & 0x7fffffffu) > 0x7f800000u;
  return static_cast<std::uint16_t>(nan ? (u >> 16) | 0x40u : (u + 0x7fffu + ((u >> 16) & 1u)) >> 16);
}

inline float fromBf16(std::uint16_t b) {
  const std::uint32_t u = static_cast<std::uint32_t>(b) << 16;
  float f;
  std::memcpy(&f, &u, sizeof(f));
  return f;
}

}  // namespace model
}  // namespace pcl_hfl
