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

/** The input as a file, for the readers that take a path (one file per process, rewritten for every input). */
inline const std::string& inputFile(const std::uint8_t* data, std::size_t size, const char* suffix) {
  std::string& path = inputPath();
  if (path.empty()) {
    path = "/tmp/pcl_hfl_fuzz." + std::to_string(::getpid()) + suffix;
    std::atexit([] { std::remove(inputPath().c_str()); });
  }
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return path;
}

template <typename Read>
void expectOnlyTypedErrors(Read&& read) {
  try {
    read();
  } catch (const pcl_hfl::Exception& e) {
    const std::string what = e.what();
    if (what.size() >= 200 || what.find('\n') != std::string::npos) {
      std::fprintf(stderr, "message of %zu characters: %.400s\n", what.size(), what.c_str());
      std::abort();
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "a foreign exception left the reader: %.400s\n", e.what());
    std::abort();
  }
}

}  // namespace pcl_hfl_fuzz
