// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file random.h Counter-based random numbers: every draw is a pure function of a seed and a few keys, so a world,
 *  a scan or a single ray comes out the same whatever the thread count or evaluation order. std::random_device and
 *  std::*_distribution are avoided on purpose (the latter's mappings differ between standard libraries). */
#include <cmath>
#include <cstdint>

namespace pcl_hfl {
namespace simulation {

/** The splitmix64 finaliser: a bijective 64-bit mix with good avalanche. */
inline std::uint64_t mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

/** Hash of a seed and up to three keys (e.g. seed, scan, ray): the key of an independent random stream. */
inline std::uint64_t hashKeys(std::uint64_t seed, std::uint64_t a, std::uint64_t b = 0, std::uint64_t c = 0) {
  return mix64(mix64(mix64(mix64(seed) ^ a) ^ b) ^ c);
}

/** A small sequential generator (splitmix64 stream) with our own mappings to uniform and normal variates. Cheap to
 *  construct: make one per object, per scan or per ray from hashKeys(...) instead of sharing one. */
class Random {
 public:
  explicit Random(std::uint64_t key) : state_(key) {}
  Random(std::uint64_t seed, std::uint64_t a, std::uint64_t b = 0, std::uint64_t c = 0)
      : state_(hashKeys(seed, a, b, c)) {}

  std::uint64_t next() {
    state_ += 0x9e3779b97f4a7c15ULL;
    std::uint64_t z = state_;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  /** Uniform in [0, 1) with 53 random bits. */
  double uniform() { return static_cast<double>(next() >> 11) * (1.0 / 9007199254740992.0); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /** Uniform integer in [0, n) (n > 0); the modulo bias is below 2^-32 for the sizes used here. */
  std::uint32_t below(std::uint32_t n) { return static_cast<std::uint32_t>((next() >> 32) % n); }
  bool chance(double p) { return uniform() < p; }
  /** Standard normal variate (Box-Muller, one value per call). */
  double normal() {
    const double u1 = 1.0 - uniform();  // (0, 1]
    const double u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }
  /** Exponential variate with the given rate (mean 1/rate). */
  double exponential(double rate) { return -std::log(1.0 - uniform()) / rate; }

 private:
  std::uint64_t state_;
};

/** Smooth 2-D value noise in [-1, 1] from a seed: the building block of terrain, density and species patches. */
double valueNoise(std::uint64_t seed, double x, double y);
/** Sum of `octaves` value-noise layers (frequency doubling, amplitude halving), normalized to about [-1, 1]. */
double fractalNoise(std::uint64_t seed, double x, double y, int octaves);

}  // namespace simulation
}  // namespace pcl_hfl
