// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/simulation/material.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace simulation {

namespace {
// Reflectivities are typical 905 nm values (soil ~0.3, asphalt ~0.1, leaves ~0.5, bark ~0.35). Extinction
// coefficients give crowns of a few metres a transmission of a few to a few tens of percent, as measured for
// eucalypt and pine canopies; undergrowth is denser.
const MaterialProperties kTable[] = {
    {"soil", 0.30f, 0.0f, true},      {"trail", 0.35f, 0.0f, true},     {"road", 0.10f, 0.0f, true},
    {"sidewalk", 0.40f, 0.0f, true},  {"bark", 0.35f, 0.0f, false},     {"dead_wood", 0.45f, 0.0f, false},
    {"leaves", 0.50f, 0.35f, false},  {"needles", 0.45f, 0.55f, false}, {"shrub", 0.45f, 1.2f, false},
    {"wall", 0.55f, 0.0f, false},     {"roof", 0.25f, 0.0f, false},     {"car_body", 0.60f, 0.0f, false},
    {"glass", 0.05f, 0.0f, false},    {"rubber", 0.04f, 0.0f, false},   {"metal", 0.50f, 0.0f, false},
};
static_assert(sizeof(kTable) / sizeof(kTable[0]) == static_cast<std::size_t>(Material::kCount), "one entry each");
}  // namespace

const MaterialProperties& materialProperties(Material m) {
  const auto i = static_cast<std::size_t>(m);
  if (i >= static_cast<std::size_t>(Material::kCount)) throw InvalidInputError("unknown material code");
  return kTable[i];
}

}  // namespace simulation
}  // namespace pcl_hfl
