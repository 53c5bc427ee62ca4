// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Checks a FLANN search structure (the bytes FLANN's saveIndex wrote) before FLANN's loadIndex reads it. FLANN's
// loader trusts its input: it indexes the rows with node fields, sizes vectors from the file and throws from a
// destructor when the stream ends early (std::terminate). An .hfli file's structure passes its CRC, but a crafted or
// mis-written one must be refused, not crash; this walk reads the stream exactly as FLANN 1.9's LoadArchive does
// (LZ4 blocks, values never straddling a block) and checks every field FLANN would trust.
#include <cstddef>
#include <string>

#include <pcl_hfl/retrieval/index_params.h>

namespace pcl_hfl {
namespace retrieval {
namespace detail {

/** \throws FormatError naming \p path unless \p data holds exactly one structure of \p mode (kdtree or kmeans) over
 *  \p rows rows of \p dim values with the tree count / branching of \p params, as this build's FLANN writes it. */
void checkFlannStructure(const char* data, std::size_t size, const IndexParams& params, std::size_t rows,
                         std::size_t dim, const std::string& path);

}  // namespace detail
}  // namespace retrieval
}  // namespace pcl_hfl
