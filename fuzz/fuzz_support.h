// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// What every fuzz target checks of its reader, whatever the input (docs/reliability.md): it returns or throws one of
// pcl_hfl's typed errors with a one-line message under 200 characters. A foreign exception or a long message
// aborts, which libFuzzer reports as a crash; the sanitizers report memory errors, leaks and undefined behaviour.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>

#include <unistd.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl_fuzz {

inline std::string& inputPath() {
  static std::string path;
  return path;
}

/** The input as a file, for the readers that take a path (one file per process, rewritten for every input). In
 *  memory (/dev/shm) where there is one: on ext4 a file truncated and rewritten is flushed to the disk when it is
 *  closed, which made the file readers' targets 20 times slower than their parsing. */
inline const std::string& inputFile(const std::uint8_t* data, std::size_t size, const char* suffix) {
  std::string& path = inputPath();
  if (path.empty()) {
    const char* dir = std::getenv("PCL_HFL_FUZZ_TMPDIR");
    if (dir == nullptr || *dir == '\0') dir = ::access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    path = std::string(dir) + "/pcl_hfl_fuzz." + std::to_string(::getpid()) + suffix;
    std::atexit([] { std::remove(inputPath().c_str()); });
  }
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return path;
}

/** Runs \p read: a pcl_hfl error of one line under \p max_message characters is fine, anything else aborts. */
template <typename Read>
void expectOnlyTypedErrors(Read&& read, std::size_t max_message = 200) {
  try {
    read();
  } catch (const pcl_hfl::Exception& e) {
    const std::string what = e.what();
    if (what.size() >= max_message || what.find('\n') != std::string::npos) {
      std::fprintf(stderr, "message of %zu characters: %.400s\n", what.size(), what.c_str());
      std::abort();
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "a foreign exception left the reader: %.400s\n", e.what());
    std::abort();
  }
}

}  // namespace pcl_hfl_fuzz
