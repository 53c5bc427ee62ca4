// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file material.h What a lidar pulse meets: the surface classes of the simulated worlds and how each reflects
 *  (near-infrared reflectivity) or, for foliage, attenuates (a turbid medium with an extinction coefficient). The
 *  class code is also the per-point ground-truth label written beside the clouds. */
#include <cstdint>
#include <string>

namespace pcl_hfl {
namespace simulation {

/** Surface classes; the numeric values are the label codes in truth files (keep them stable). */
enum class Material : std::uint8_t {
  kSoil = 0,       ///< forest floor, grass
  kTrail = 1,      ///< compacted trail surface
  kRoad = 2,       ///< asphalt
  kSidewalk = 3,   ///< concrete pavement
  kBark = 4,       ///< trunks and branches
  kDeadWood = 5,   ///< fallen logs and stumps
  kLeaves = 6,     ///< broadleaf crown volume
  kNeedles = 7,    ///< conifer crown volume
  kShrub = 8,      ///< undergrowth volume
  kWall = 9,       ///< building facades
  kRoof = 10,      ///< building roofs
  kCarBody = 11,   ///< painted metal
  kGlass = 12,     ///< car windows (mostly absorbs/deflects the pulse)
  kRubber = 13,    ///< tyres
  kMetal = 14,     ///< poles, signs
  kCount = 15
};

/** How a material answers a pulse. Volumes are closed, outward-wound hulls filled with a turbid medium: a pulse
 *  inside travels an exponentially distributed free path (rate = extinction) before a partial return. */
struct MaterialProperties {
  const char* name;
  float reflectivity;  ///< Lambertian near-infrared reflectivity (0..1)
  float extinction;    ///< 1/m inside a volume; 0 for solid surfaces
  bool ground;         ///< terrain surface (what a ground filter should remove)
};

/** The table entry of \p m. */
const MaterialProperties& materialProperties(Material m);
inline bool isVolume(Material m) { return materialProperties(m).extinction > 0.0f; }
inline bool isGround(Material m) { return materialProperties(m).ground; }

}  // namespace simulation
}  // namespace pcl_hfl
