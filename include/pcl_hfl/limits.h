// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file limits.h The largest inputs pcl_hfl accepts. Readers check a file's claims against these (and against the
 *  file's size) before allocating, and writers refuse what a reader would refuse. docs/reliability.md says why. */
#include <cstddef>
#include <cstdint>

namespace pcl_hfl {

/** Points of one cloud (WIDTH x HEIGHT of a PCD): the octree packs point indices in 32 bits and the reader holds
 *  the x, y, z of each point in double precision, so 2^30 points already take 24 GiB before the network runs. */
constexpr std::uint64_t kMaxPointsPerCloud = std::uint64_t(1) << 30;

/** Descriptors in one .desc file or index: a PCD holds at most 2^32 - 1 points (uint32 WIDTH), and every form of a
 *  descriptor file converts into every other. */
constexpr std::uint64_t kMaxDescriptors = 0xffffffffu;

/** Values per descriptor (HOTFormerLoc's is 256). */
constexpr std::uint32_t kMaxDescriptorSize = std::uint32_t(1) << 20;

/** Bytes of a descriptor name (names are input paths: Linux's PATH_MAX). Names are UTF-8 without control characters,
 *  so they print as one field of a TSV row or a CSV line. */
constexpr std::size_t kMaxNameBytes = 4096;

}  // namespace pcl_hfl
