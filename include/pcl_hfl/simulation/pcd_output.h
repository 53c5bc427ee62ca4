#pragma once
/** \file pcd_output.h Writes the simulator's clouds as binary PCD v0.7 that PCL (and every PCD reader) loads, byte
 *  for byte the same for the same points, through an atomic temporary-and-rename; and the raw per-point label files
 *  that sit beside them in truth/. */
#include <cstdint>
#include <string>
#include <vector>

namespace pcl_hfl {
namespace simulation {

/** One PCD field: name and type, 'F' (float32) or 'U' (uint8). */
struct PcdField {
  std::string name;
  char type = 'F';
  std::size_t size() const { return type == 'F' ? 4 : 1; }
};

/** Writes \p points records of \p record_bytes packed bytes laid out as \p fields, unorganised unless \p width x
 *  \p height is given (width * height must equal points). \throws IOError. */
void writeBinaryPcd(const std::string& path, const std::vector<PcdField>& fields, const void* records,
                    std::size_t points, std::size_t width = 0, std::size_t height = 0);

/** The PCD header writeBinaryPcd writes. */
std::string pcdHeader(const std::vector<PcdField>& fields, std::size_t points, std::size_t width, std::size_t height);

/** Writes one byte per point (a Material code). \throws IOError. */
void writeLabels(const std::string& path, const std::vector<std::uint8_t>& labels);

}  // namespace simulation
}  // namespace pcl_hfl
