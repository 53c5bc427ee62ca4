// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file world_generator.h Turns WorldOptions into a World: the one entry point that dispatches on the kind, so
 *  callers never care which generator furnished a place. */
#include <pcl_hfl/simulation/world.h>

namespace pcl_hfl {
namespace simulation {

/** Generates the world \p params describe; the same parameters give the same world, bit for bit.
 *  \throws InvalidInputError for sizes below 50 m or above 20 km, or other unusable parameters. */
World::Ptr generateWorld(const WorldOptions& params);

}  // namespace simulation
}  // namespace pcl_hfl
