// SPDX-License-Identifier: BSD-3-Clause
// map_and_query: build a place-recognition map from .pcd scans and ask which scan the last one looks like.
//
//   map_and_query [--save DIR] MAP1.pcd MAP2.pcd ... QUERY.pcd
//
// Every file but the last is added to the map (scan i at position x = i, as a stand-in for its real pose); the last
// one is the query. Prints the 3 best matches (id, name, descriptor distance); --save DIR writes the whole map, which
// pcl_hfl_query and PlaceRecognizer::load read back.
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <pcl/io/pcd_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <pcl_hfl/place_recognizer.h>

int main(int argc, char** argv) {
  // Arguments: an optional "--save DIR", then at least two clouds.
  std::string save_dir;
  std::vector<std::string> files;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--save") == 0 && i + 1 < argc)
      save_dir = argv[++i];
    else
      files.emplace_back(argv[i]);
  }
  if (files.size() < 2) {
    std::fprintf(stderr, "usage: %s [--save DIR] MAP1.pcd [MAP2.pcd ...] QUERY.pcd\n", argv[0]);
    return 2;
  }

  try {
    // The default Options: the shipped default model, exact L2 search, no exclude-recent window (a loop-closure
    // program would set config.exclude_recent so that the scans just before the query never match).
    pcl_hfl::PlaceRecognizer::Options config;
    pcl_hfl::PlaceRecognizer recognizer(config);

    pcl::PointCloud<pcl::PointXYZ> cloud;
    for (std::size_t i = 0; i < files.size(); ++i) {
      if (pcl::io::loadPCDFile<pcl::PointXYZ>(files[i], cloud) < 0) {
        std::fprintf(stderr, "%s: cannot read %s\n", argv[0], files[i].c_str());
        return 1;
      }
      if (i + 1 < files.size()) {
        // One network pass per scan; the id is 0, 1, 2, ... in the order of the calls.
        pcl_hfl::retrieval::Position position;
        position.x = static_cast<double>(i);
        const std::size_t id = recognizer.addScan(cloud, position, files[i]);
        std::printf("added scan %zu: %s (%zu points)\n", id, files[i].c_str(), cloud.size());
        continue;
      }
      // The last file: query the map (the query is not added), best match first.
      const auto matches = recognizer.query(cloud, 3);
      std::printf("query %s: %zu match(es)\n", files[i].c_str(), matches.size());
      for (const auto& m : matches)
        std::printf("  id %zu  %s  distance %.4f\n", m.id, m.name.c_str(), m.distance);
      if (!matches.empty())
        std::printf("best match: id %zu (%s)\n", matches[0].id, matches[0].name.c_str());
    }

    if (!save_dir.empty()) {
      recognizer.save(save_dir);  // atomic: DIR/current points at a complete map
      std::printf("map of %zu scans saved to %s\n", recognizer.size(), save_dir.c_str());
    }
  } catch (const pcl_hfl::Exception& e) {  // the library's errors: bad clouds, missing model, I/O
    std::fprintf(stderr, "%s: %s\n", argv[0], e.what());
    return 1;
  }
  return 0;
}
