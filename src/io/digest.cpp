// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/io/digest.h>

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <tuple>
#include <vector>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <xxhash.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace io {

namespace {

std::string hex64(std::uint64_t h) {
  char buf[17];
  std::snprintf(buf, sizeof(buf), "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

/** Closes the descriptor on every path out. */
struct FileDescriptor {
  int fd;
  ~FileDescriptor() { ::close(fd); }
};

}  // namespace

std::string digestHex(const std::string& bytes) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 0x100000001b3ULL;
  }
  return hex64(h);
}

std::string digestFileHex(const std::string& path) {
  const FileDescriptor file{::open(path.c_str(), O_RDONLY | O_CLOEXEC)};
  if (file.fd < 0) throw IOError("cannot open '" + path + "': " + std::strerror(errno));
  struct stat st;
  if (::fstat(file.fd, &st) != 0) throw IOError("cannot stat '" + path + "': " + std::strerror(errno));
  // Tools ask for the identity before loading the model and the loader asks again: one pass is enough.
  using Key = std::tuple<dev_t, ino_t, off_t, std::int64_t, long>;
  const Key key{st.st_dev, st.st_ino, st.st_size, st.st_mtim.tv_sec, st.st_mtim.tv_nsec};
  static std::mutex mutex;
  static std::map<Key, std::string> known;
  {
    std::lock_guard<std::mutex> lock(mutex);
    const auto it = known.find(key);
    if (it != known.end()) return it->second;
  }
  ::posix_fadvise(file.fd, 0, 0, POSIX_FADV_SEQUENTIAL);
  XXH3_state_t* state = XXH3_createState();
  if (!state) throw IOError("cannot hash '" + path + "': out of memory");
  const std::unique_ptr<XXH3_state_t, XXH_errorcode (*)(XXH3_state_t*)> owner(state, XXH3_freeState);
  XXH3_64bits_reset(state);
  std::vector<char> block(std::size_t(1) << 20);
  for (;;) {
    const ssize_t got = ::read(file.fd, block.data(), block.size());
    if (got < 0 && errno == EINTR) continue;
    if (got < 0) throw IOError("cannot read '" + path + "': " + std::strerror(errno));
    if (got == 0) break;
    XXH3_64bits_update(state, block.data(), static_cast<std::size_t>(got));
  }
  const std::string digest = "xxh3-64:" + hex64(XXH3_64bits_digest(state));
  std::lock_guard<std::mutex> lock(mutex);
  known.emplace(key, digest);
  return digest;
}

}  // namespace io
}  // namespace pcl_hfl
