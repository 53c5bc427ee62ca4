// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// The object meshes worlds are furnished with: tree species (with their fallen and cut twins), undergrowth, logs,
// poles and car models. Each call appends prototypes to the world and returns the indices of the new ones.
#include <cstdint>
#include <vector>

#include <pcl_hfl/simulation/world.h>

namespace pcl_hfl {
namespace simulation {
namespace detail {

enum class Species { kEucalypt, kPine, kBroadleaf, kSapling };

/** \p variants standing trees of \p species (each with a fallen and a stump twin); returns the standing ones. */
std::vector<std::uint32_t> addTreePrototypes(World& world, Species species, int variants, std::uint64_t seed);
std::vector<std::uint32_t> addShrubPrototypes(World& world, int variants, std::uint64_t seed);
std::vector<std::uint32_t> addLogPrototypes(World& world, int variants, std::uint64_t seed);
/** Street lamps and sign posts; the lamp arm points along +x. */
std::vector<std::uint32_t> addPolePrototypes(World& world);
/** Sedans, hatchbacks, SUVs and vans, \p variants in all; length along +x. */
std::vector<std::uint32_t> addCarPrototypes(World& world, int variants, std::uint64_t seed);

}  // namespace detail
}  // namespace simulation
}  // namespace pcl_hfl
