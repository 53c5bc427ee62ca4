// SPDX-License-Identifier: BSD-3-Clause
#pragma once
// Small synthetic lidar-like scenes and the tiny model they are described with, for the facade and pipeline tests.
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <string>

#include <pcl/io/pcd_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <pcl_hfl/octree/octree.h>

#include "test_support.h"

namespace pcl_hfl_test {

/** A ground plane with a few boxes whose sizes and places depend on `seed`: different seeds give different places. */
inline pcl_hfl::PointMatrix syntheticScene(unsigned seed, int num_points = 1200) {
  std::mt19937 rng(seed * 7919u + 17u);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  struct Box { float x, y, sx, sy, h; };
  Box boxes[4];
  for (Box& b : boxes) b = {u(rng) * 30.f - 15.f, u(rng) * 30.f - 15.f, 1.f + 4.f * u(rng), 1.f + 4.f * u(rng), 1.f + 8.f * u(rng)};
  pcl_hfl::PointMatrix p(num_points, 3);
  for (int i = 0; i < num_points; ++i) {
    if (i % 3 == 0) {  // ground
      p.row(i) << u(rng) * 40.f - 20.f, u(rng) * 40.f - 20.f, 0.05f * u(rng);
    } else {           // a box surface
      const Box& b = boxes[i % 4];
      p.row(i) << b.x + b.sx * (u(rng) - 0.5f), b.y + b.sy * (u(rng) - 0.5f), b.h * u(rng);
    }
  }
  return p;
}

inline pcl::PointCloud<pcl::PointXYZ> toPclCloud(const pcl_hfl::PointMatrix& m) {
  pcl::PointCloud<pcl::PointXYZ> c;
  for (Eigen::Index i = 0; i < m.rows(); ++i) c.push_back(pcl::PointXYZ(m(i, 0), m(i, 1), m(i, 2)));
  return c;
}

inline void writeScenePcd(const std::string& path, unsigned seed, int num_points = 1200) {
  pcl::io::savePCDFileBinary(path, toPclCloud(syntheticScene(seed, num_points)));
}

/** The tiny-cswp fixture structure (channels 16,32; the released layout otherwise). */
inline const char* tinyModelConfig() {
  return "[MODEL]\nmodel=HOTFormerLoc\nchannels=16,32\nnum_blocks=2,2\nnum_heads=2,4\nnum_pyramid_levels=3\n"
         "ct_size=1\nct_propagation=False\nADaPE_mode=cov\npatch_size=16\ninput_features=P\n"
         "downsample_input_embeddings=True\nnum_input_downsamples=2\ndisable_RPE=False\ngrad_checkpoint=True\n"
         "conv_norm=layernorm\nfeature_size=32\noutput_dim=256\npooling=PyramidAttnPoolMixer\n"
         "k_pooled_tokens=74,36,18\ncoordinates=cartesian\nnormalize_embeddings=True\n";
}

/** Where the tiny model's files are: the shared fixture (official weights) when ../shared is there, else a config
 *  written into `dir` (used with seeded random weights). */
struct TinyModel {
  std::string config_path;
  std::string weights_path;  ///< empty: use random weights
};

inline TinyModel tinyModel(const TempDir& dir) {
  TinyModel m;
  const std::string fixture = sharedDir().empty() ? "" : sharedDir() + "/fixtures/hotformerloc/tiny-cswp";
  if (!fixture.empty() && pathExists(fixture + "/weights.pth")) {
    m.config_path = fixture + "/model.cfg";
    m.weights_path = fixture + "/weights.pth";
  } else {
    m.config_path = dir / "tiny.cfg";
    std::ofstream(m.config_path) << tinyModelConfig();
  }
  return m;
}

}  // namespace pcl_hfl_test
