#include <pcl_hfl/io/digest.h>

#include <cstdint>
#include <cstdio>

#include <pcl_hfl/io/atomic_file.h>

namespace pcl_hfl {
namespace io {

std::string digestHex(const std::string& bytes) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 0x100000001b3ULL;
  }
  char buf[17];
  std::snprintf(buf, sizeof(buf), "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

std::string digestFileHex(const std::string& path) { return digestHex(readFile(path)); }

}  // namespace io
}  // namespace pcl_hfl
