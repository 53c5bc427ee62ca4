// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/data_files.h>

#include <cstdlib>
#include <filesystem>
#include <set>

#include <dlfcn.h>

namespace pcl_hfl {

namespace fs = std::filesystem;

namespace {

// <prefix>/share/pcl_hfl/models beside <prefix>/lib*/libpcl_hfl_core.so, wherever the package was installed to.
std::string installedBesideTheLibrary() {
  Dl_info info{};
  if (!dladdr(reinterpret_cast<void*>(&modelDirectories), &info) || !info.dli_fname) return {};
  std::error_code ec;
  const fs::path lib = fs::canonical(info.dli_fname, ec);
  if (ec) return {};
  return (lib.parent_path().parent_path() / "share" / "pcl_hfl" / "models").string();
}

}  // namespace

std::vector<std::string> modelDirectories() {
  std::vector<std::string> dirs;
  if (const char* env = std::getenv("PCL_HFL_MODELS_DIR"); env && *env) dirs.emplace_back(env);
  // An installed library finds its own prefix's models first, even while the source tree it was built from exists.
  const std::string relocated = installedBesideTheLibrary();
  if (!relocated.empty()) dirs.push_back(relocated);
  dirs.emplace_back(std::string(PCL_HFL_DATA_DIR_BUILD) + "/models");
  dirs.emplace_back(std::string(PCL_HFL_DATA_DIR_INSTALL) + "/models");
  return dirs;
}

std::string findModelFile(const std::string& file) {
  std::error_code ec;
  for (const auto& dir : modelDirectories()) {
    const fs::path p = fs::path(dir) / file;
    if (fs::is_regular_file(p, ec)) return p.string();
  }
  return {};
}

std::vector<std::string> presetNames() {
  std::set<std::string> names;
  std::error_code ec;
  for (const auto& dir : modelDirectories())
    for (const auto& entry : fs::directory_iterator(dir, ec))
      if (entry.path().extension() == ".cfg") names.insert(entry.path().stem().string());
  return {names.begin(), names.end()};
}

}  // namespace pcl_hfl
