// SPDX-License-Identifier: BSD-3-Clause
// ModelConfig: the official [MODEL] format, the shipped presets, and clear errors.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <unistd.h>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/model/model_config.h>

#include "test_support.h"

namespace {

using pcl_hfl::ModelConfig;

const std::string kTiny = R"([MODEL]
model=HOTFormerLoc
channels=16,32
num_blocks=2,2
num_heads=2,4
num_pyramid_levels=3
ct_size=1
ct_propagation=False
ADaPE_mode=cov
patch_size=16
input_features=P
downsample_input_embeddings=True
num_input_downsamples=2
disable_RPE=False
grad_checkpoint=True
conv_norm=layernorm
feature_size=32
output_dim=256
pooling=PyramidAttnPoolMixer
k_pooled_tokens=74,36,18

coordinates=cartesian

normalize_embeddings=True
)";

void expectError(const std::string& text, const std::string& needle) {
  try {
    ModelConfig::fromString(text, "t.cfg");
    ADD_FAILURE() << "no ModelError for: " << needle;
  } catch (const pcl_hfl::ModelError& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

std::string replaced(std::string text, const std::string& from, const std::string& to) {
  text.replace(text.find(from), from.size(), to);
  return text;
}

TEST(ModelConfig, ParsesTheOfficialFormat) {
  const ModelConfig c = ModelConfig::fromString(kTiny);
  EXPECT_EQ(c.channels, (std::vector<int>{16, 32}));
  EXPECT_EQ(c.num_heads, (std::vector<int>{2, 4}));
  EXPECT_EQ(c.k_pooled_tokens, (std::vector<int>{74, 36, 18}));
  EXPECT_EQ(c.adape_mode, "cov");
  EXPECT_EQ(c.patch_size, 16);
  EXPECT_EQ(c.feature_size, 32);
  EXPECT_TRUE(c.grad_checkpoint);
  EXPECT_FALSE(c.cylindrical());
  EXPECT_EQ(c.getStageDepth(), 5);
  EXPECT_EQ(c.getPyramidDepth(2), 2);
}

TEST(ModelConfig, MissingAdapeKeyMeansOff) {
  const ModelConfig c = ModelConfig::fromString(replaced(kTiny, "ADaPE_mode=cov\n", ""));
  EXPECT_FALSE(c.useAdape());
  EXPECT_FALSE(ModelConfig::fromString(replaced(kTiny, "ADaPE_mode=cov", "ADaPE_mode=None")).useAdape());
}

TEST(ModelConfig, InferenceSection) {
  const ModelConfig c =
      ModelConfig::fromString(kTiny + "[INFERENCE]\noctree_depth=9\nnormalize_points=False\nval_batch_size=256\n"
                              "crop_radius=40.5\n");
  EXPECT_EQ(c.octree_depth, 9);
  EXPECT_FALSE(c.normalize_points);
  EXPECT_EQ(c.val_batch_size, 256);
  EXPECT_EQ(c.crop_radius, 40.5);
  EXPECT_EQ(ModelConfig::fromString(kTiny).crop_radius, 0.0);  // the official pipeline: no crop
  expectError(kTiny + "[INFERENCE]\ncrop_radius=-1\n", "crop_radius");
  EXPECT_EQ(c.height_band, 0.0);  // the official pipeline: no band
  const ModelConfig banded = ModelConfig::fromString(kTiny + "[INFERENCE]\nnormalize_points=True\nheight_band=0.15\n");
  EXPECT_EQ(banded.height_band, 0.15);
  EXPECT_EQ(banded.preprocessing().height_band, 0.15);
  expectError(kTiny + "[INFERENCE]\nheight_band=-0.1\n", "height_band");
  expectError(kTiny + "[INFERENCE]\nheight_band=nan\n", "height_band");
  EXPECT_EQ(c.preprocessing().yaw_alignment, pcl_hfl::YawAlignment::None);
  EXPECT_EQ(ModelConfig::fromString(kTiny + "[INFERENCE]\nnormalize_points=True\nyaw_alignment=Centroid\n")
                .preprocessing().yaw_alignment,
            pcl_hfl::YawAlignment::Centroid);
  expectError(kTiny + "[INFERENCE]\nyaw_alignment=north\n", "yaw_alignment");
  EXPECT_EQ(c.preprocessing().normalization_centre, pcl_hfl::NormalizationCentre::BoundingBox);
  EXPECT_EQ(ModelConfig::fromString(kTiny + "[INFERENCE]\nnormalize_points=True\ncrop_radius=30\nnormalize_centre=Sensor\n")
                .preprocessing().normalization_centre,
            pcl_hfl::NormalizationCentre::Sensor);
  expectError(kTiny + "[INFERENCE]\nnormalize_points=True\nnormalize_centre=sensor\n", "needs crop_radius");
  expectError(kTiny + "[INFERENCE]\ncrop_radius=30\nnormalize_centre=mean\n", "normalize_centre");
  expectError(kTiny + "[INFERENCE]\ndilation=2\n", "unknown key 'dilation' in [inference]");
}

TEST(ModelConfig, RejectsUnknownKeysSectionsAndValues) {
  expectError(kTiny + "pach_size=12\n", "unknown key 'pach_size'");
  expectError(kTiny + "[TRAIN]\nlr=1\n", "unknown section [train]");
  expectError(replaced(kTiny, "patch_size=16", "patch_size=sixteen"), "'patch_size' = 'sixteen': not an integer");
  expectError(replaced(kTiny, "ct_propagation=False", "ct_propagation=maybe"), "not a boolean");
  expectError(kTiny + "patch_size=12\n", "duplicate key 'patch_size'");
  expectError(replaced(kTiny, "[MODEL]\n", ""), "outside a [MODEL]");
  expectError("", "no [MODEL] section");
  expectError(replaced(kTiny, "num_heads=2,4", "num_heads=3,4"), "num_heads");
  expectError(replaced(kTiny, "ADaPE_mode=cov", "ADaPE_mode=pos"), "ADaPE_mode");
  expectError(replaced(kTiny, "k_pooled_tokens=74,36,18", "k_pooled_tokens=74,36"), "k_pooled_tokens");
  expectError(replaced(kTiny, "feature_size=32", "feature_size=64"), "feature_size");
  expectError(replaced(kTiny, "coordinates=cartesian", "coordinates=polar"), "coordinates");
  expectError(kTiny + "[INFERENCE]\noctree_depth=6\n", "octree_depth");
}

TEST(ModelConfig, ReadsTheFixtureConfigs) {
  PCL_HFL_REQUIRE_SHARED("fixtures/hotformerloc/tiny-wildplaces/model.cfg");
  const ModelConfig c = ModelConfig::fromFile(pcl_hfl_test::sharedDir() + "/fixtures/hotformerloc/tiny-wildplaces/model.cfg");
  EXPECT_TRUE(c.cylindrical());
  EXPECT_FALSE(c.useAdape());
  EXPECT_EQ(c.k_pooled_tokens, (std::vector<int>{148, 72, 36}));
  EXPECT_THROW(ModelConfig::fromFile("/nonexistent/model.cfg"), pcl_hfl::IOError);
}

TEST(ModelConfig, ShippedPresets) {
  const auto names = ModelConfig::presetNames();
  for (const char* n : {"cs-wild-places", "wild-places", "oxford", "cs-campus3d"})
    EXPECT_NE(std::find(names.begin(), names.end(), n), names.end()) << n;
  const ModelConfig cswp = ModelConfig::preset("cs-wild-places");
  EXPECT_EQ(cswp.patch_size, 64);
  EXPECT_EQ(cswp.octree_depth, 7);
  EXPECT_TRUE(cswp.normalize_points);
  const ModelConfig wp = ModelConfig::preset("wild-places");
  EXPECT_TRUE(wp.cylindrical());
  EXPECT_FALSE(wp.useAdape());
  EXPECT_EQ(wp.patch_size, 48);
  const ModelConfig ox = ModelConfig::preset("oxford");
  EXPECT_EQ(ox.octree_depth, 9);
  EXPECT_FALSE(ox.normalize_points);
  EXPECT_EQ(ox.val_batch_size, 256);
  EXPECT_EQ(ModelConfig::preset("cs-campus3d").k_pooled_tokens, (std::vector<int>{148, 72, 36}));
  try {
    ModelConfig::preset("no-such-preset");
    ADD_FAILURE();
  } catch (const pcl_hfl::ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("cs-wild-places"), std::string::npos) << e.what();
  }
}

// The released [MODEL]-only configs (models/hotformerloc_*_cfg.txt of the official code), key for key as spec §1
// lists them.
std::string releasedConfig(const std::string& name, bool adape, int patch, const std::string& pooled,
                           const std::string& coordinates) {
  return "[MODEL]\nmodel = HOTFormerLoc-" + name +
         "\nchannels = 128,256\nnum_blocks = 4,10\nnum_heads = 8,16\nnum_pyramid_levels = 3\nct_size = 1\n"
         "ct_propagation = False\n" + (adape ? "ADaPE_mode = cov\n" : "") + "patch_size = " + std::to_string(patch) +
         "\ninput_features = P\ndownsample_input_embeddings = True\nnum_input_downsamples = 2\ndisable_RPE = False\n"
         "grad_checkpoint = True\nconv_norm = layernorm\nfeature_size = 256\noutput_dim = 256\n"
         "pooling = PyramidAttnPoolMixer\nk_pooled_tokens = " + pooled + "\ncoordinates = " + coordinates +
         "\nnormalize_embeddings = True\n";
}

TEST(ModelConfig, ReleasedConfigsLoadWithTheirDatasetsEvaluationSettings) {
  struct Released {
    const char* name;
    const char* preset;
    bool adape;
    int patch;
    const char* pooled;
    const char* coordinates;
  };
  const Released released[] = {{"CSWildPlaces", "cs-wild-places", true, 64, "74,36,18", "cartesian"},
                               {"WildPlaces", "wild-places", false, 48, "148,72,36", "cylindrical"},
                               {"Oxford", "oxford", true, 48, "74,36,18", "cartesian"},
                               {"CSCampus3D", "cs-campus3d", true, 64, "148,72,36", "cartesian"}};
  pcl_hfl_test::TempDir tmp;
  for (const auto& r : released) {
    SCOPED_TRACE(r.name);
    const std::string path = tmp / (std::string("hotformerloc_") + r.preset + "_cfg.txt");
    std::ofstream(path) << releasedConfig(r.name, r.adape, r.patch, r.pooled, r.coordinates);
    const ModelConfig c = ModelConfig::fromFile(path);  // used to be refused: 'HOTFormerLoc-...' is not supported
    const ModelConfig p = ModelConfig::preset(r.preset);
    EXPECT_TRUE(c.inference_known);
    EXPECT_EQ(c.octree_depth, p.octree_depth);
    EXPECT_EQ(c.normalize_points, p.normalize_points);  // used to be silently off
    EXPECT_EQ(c.val_batch_size, p.val_batch_size);
    EXPECT_EQ(c.preprocessing().normalize, p.normalize_points);
    EXPECT_EQ(c.patch_size, p.patch_size);
    EXPECT_EQ(c.useAdape(), p.useAdape());
    EXPECT_EQ(c.cylindrical(), p.cylindrical());
  }
  // The name is matched as the official factory matches it: case-insensitively, anything containing it.
  std::ofstream(tmp / "lower.cfg") << replaced(releasedConfig("Oxford", true, 48, "74,36,18", "cartesian"),
                                               "HOTFormerLoc-Oxford", "hotformerloc-oxford");
  EXPECT_EQ(ModelConfig::fromFile(tmp / "lower.cfg").octree_depth, 9);
  std::ofstream(tmp / "other.cfg") << replaced(kTiny, "model=HOTFormerLoc", "model=PointNetVLAD");
  EXPECT_THROW(ModelConfig::fromFile(tmp / "other.cfg"), pcl_hfl::ModelError);
}

TEST(ModelConfig, UnknownInferenceSettingsAreRefusedNotGuessed) {
  // A [MODEL]-only config whose name names no dataset: preprocessing is refused with the flags to give.
  const ModelConfig c = ModelConfig::fromString(kTiny, "tiny.cfg");
  EXPECT_FALSE(c.inference_known);
  try {
    (void)c.preprocessing();
    ADD_FAILURE() << "unknown inference settings accepted";
  } catch (const pcl_hfl::ModelError& e) {
    EXPECT_NE(std::string(e.what()).find("--normalize"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("--octree-depth"), std::string::npos) << e.what();
    EXPECT_LT(std::string(e.what()).size(), 200u) << e.what();  // one line, as every message
  }
  EXPECT_TRUE(ModelConfig::fromString(kTiny + "[INFERENCE]\noctree_depth=7\nnormalize_points=True\n").inference_known);
}

TEST(ModelConfig, ModelsDirEnvironmentVariableComesFirst) {
  char tmpl[] = "/tmp/pcl_hfl_models_XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  std::ofstream(dir + "/oxford.cfg") << replaced(kTiny, "patch_size=16", "patch_size=12");
  setenv("PCL_HFL_MODELS_DIR", dir.c_str(), 1);
  EXPECT_EQ(ModelConfig::preset("oxford").patch_size, 12);
  unsetenv("PCL_HFL_MODELS_DIR");
  EXPECT_EQ(ModelConfig::preset("oxford").patch_size, 48);
  std::remove((dir + "/oxford.cfg").c_str());
  rmdir(dir.c_str());
}

}  // namespace

// Values a config supplies are clipped in messages (found by fuzz_model_config: a 170-byte pooling value made a
// 213-character message).
TEST(ModelConfig, MessagesClipTheValuesTheFileSupplies) {
  const std::string value(300, 'x');
  for (const std::string key : {"model", "pooling", "conv_norm", "input_features", "coordinates", "ADaPE_mode"}) {
    std::string text = kTiny;
    const auto at = text.find("\n" + key + "=");
    ASSERT_NE(at, std::string::npos) << key;
    const auto end = text.find('\n', at + 1);
    text.replace(at + 2 + key.size(), end - (at + 2 + key.size()), value);
    try {
      ModelConfig::fromString(text, "t.cfg").validate();
      ADD_FAILURE() << key << " accepted";
    } catch (const pcl_hfl::ModelError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(key), std::string::npos) << what;
      EXPECT_LT(what.size(), 200u) << what;
    }
  }
}
