// SPDX-License-Identifier: BSD-3-Clause
#include "retrieval/int8_scan.h"

#include <algorithm>
#include <cmath>

#include <immintrin.h>
#include <omp.h>

namespace pcl_hfl {
namespace retrieval {
namespace detail {

namespace {

// Integer dot products of `count` code rows with an int16 query; `out[i]` receives row i's sum.
using DotKernel = void (*)(const std::int8_t* codes, std::size_t count, int dim, const std::int16_t* q,
                           std::int32_t* out);

void dotsScalar(const std::int8_t* codes, std::size_t count, int dim, const std::int16_t* q, std::int32_t* out) {
  for (std::size_t i = 0; i < count; ++i) {
    const std::int8_t* c = codes + i * dim;
    std::int32_t s = 0;
    for (int d = 0; d < dim; ++d) s += static_cast<std::int32_t>(c[d]) * q[d];
    out[i] = s;
  }
}

// AVX2: 16 dimensions per step (sign-extend codes to int16, madd to int32). Needs dim % 16 == 0.
__attribute__((target("avx2"))) void dotsAvx2(const std::int8_t* codes, std::size_t count, int dim,
                                              const std::int16_t* q, std::int32_t* out) {
  for (std::size_t i = 0; i < count; ++i) {
    const std::int8_t* c = codes + i * dim;
    __m256i acc0 = _mm256_setzero_si256(), acc1 = _mm256_setzero_si256();
    int d = 0;
    for (; d + 32 <= dim; d += 32) {
      const __m256i c0 = _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(c + d)));
      const __m256i c1 = _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(c + d + 16)));
      acc0 = _mm256_add_epi32(acc0, _mm256_madd_epi16(c0, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(q + d))));
      acc1 = _mm256_add_epi32(acc1,
                              _mm256_madd_epi16(c1, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(q + d + 16))));
    }
    for (; d < dim; d += 16) {
      const __m256i c0 = _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(c + d)));
      acc0 = _mm256_add_epi32(acc0, _mm256_madd_epi16(c0, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(q + d))));
    }
    const __m256i acc = _mm256_add_epi32(acc0, acc1);
    __m128i s = _mm_add_epi32(_mm256_castsi256_si128(acc), _mm256_extracti128_si256(acc, 1));
    s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0x4e));
    s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0xb1));
    out[i] = _mm_cvtsi128_si32(s);
  }
}

DotKernel selectKernel(int dim) {
  if (dim % 16 == 0 && __builtin_cpu_supports("avx2")) return dotsAvx2;
  return dotsScalar;
}

constexpr std::size_t kBlock = 2048;

}  // namespace

void Int8Codes::extend(const float* rows, std::size_t n) {
  const std::size_t first = size();
  if (n <= first) return;
  codes_.resize(n * dim_);
  scales_.resize(n);
  for (std::size_t i = first; i < n; ++i) {
    const float* r = rows + i * dim_;
    float amax = 0.0f;
    for (int d = 0; d < dim_; ++d) amax = std::max(amax, std::fabs(r[d]));
    const float scale = amax > 0.0f ? amax / 127.0f : 1.0f;
    std::int8_t* c = codes_.data() + i * dim_;
    for (int d = 0; d < dim_; ++d) c[d] = static_cast<std::int8_t>(std::lround(r[d] / scale));
    scales_[i] = scale;
  }
}

std::vector<Candidate> Int8Codes::scan(const float* query, const float* row_norms, std::size_t shortlist) const {
  const std::size_t n = size();
  shortlist = std::min(shortlist, n);
  if (shortlist == 0) return {};
  // int16 query levels, kept small enough that a dim-long sum of 127 * level cannot overflow int32.
  const double max_level = std::min(32767.0, std::floor(2147483647.0 / (127.0 * dim_)));
  float qmax = 0.0f, qnorm = 0.0f;
  for (int d = 0; d < dim_; ++d) {
    qmax = std::max(qmax, std::fabs(query[d]));
    qnorm += query[d] * query[d];
  }
  const float qscale = qmax > 0.0f ? static_cast<float>(qmax / max_level) : 1.0f;
  std::vector<std::int16_t> q16(dim_);
  for (int d = 0; d < dim_; ++d) q16[d] = static_cast<std::int16_t>(std::lround(query[d] / qscale));
  const DotKernel kernel = selectKernel(dim_);

  const int threads = std::max(1, std::min<int>(omp_get_max_threads(), static_cast<int>(n / kBlock) + 1));
  std::vector<TopK> partial(threads, TopK(shortlist));
#pragma omp parallel num_threads(threads)
  {
    const int t = omp_get_thread_num();
    const std::size_t begin = n * t / threads, end = n * (t + 1) / threads;
    std::int32_t dots[kBlock];
    TopK& sel = partial[t];
    float worst = sel.worst();
    for (std::size_t b = begin; b < end; b += kBlock) {
      const std::size_t count = std::min(kBlock, end - b);
      kernel(codes_.data() + b * dim_, count, dim_, q16.data(), dots);
      for (std::size_t i = 0; i < count; ++i) {
        const float dist = row_norms[b + i] + qnorm - 2.0f * qscale * scales_[b + i] * static_cast<float>(dots[i]);
        if (dist < worst) {
          sel.push(dist, b + i);
          worst = sel.worst();
        }
      }
    }
  }
  for (int t = 1; t < threads; ++t) partial[0].merge(partial[t]);
  return partial[0].take();
}

}  // namespace detail
}  // namespace retrieval
}  // namespace pcl_hfl
