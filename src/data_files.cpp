#include <pcl_hfl/data_files.h>

#include <cstdlib>
#include <filesystem>
#include <set>

namespace pcl_hfl {

namespace fs = std::filesystem;

std::vector<std::string> modelDirectories() {
  std::vector<std::string> dirs;
  if (const char* env = std::getenv("PCL_HFL_MODELS_DIR"); env && *env) dirs.emplace_back(env);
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
