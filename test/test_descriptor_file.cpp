// SPDX-License-Identifier: BSD-3-Clause
// The .desc file (binary and PCD forms), the text export, and the registered signature point type.
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>

#include <gtest/gtest.h>

#include "test_support.h"
#include <pcl/io/pcd_io.h>
#include <pcl/kdtree/kdtree_flann.h>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/descriptor_cloud.h>
#include <pcl_hfl/point_types.h>

#include "io/model_identity_json.h"

using namespace pcl_hfl;

namespace {

using pcl_hfl_test::TempDir;

io::DescriptorSet makeSet(std::size_t n, int dim, unsigned seed, const std::string& preset = "cswp") {
  io::DescriptorSet s;
  s.descriptor_size = dim;
  s.model = {preset, "cfg-" + preset, "w4567", "normalise=bbox;depth=7"};  // another preset, another config
  std::mt19937 rng(seed);
  std::normal_distribution<float> g;
  std::vector<float> v(dim);
  for (std::size_t i = 0; i < n; ++i) {
    for (auto& x : v) x = g(rng);
    s.append("run1/cloud " + std::to_string(i) + ".pcd", v.data());
  }
  return s;
}

void expectSame(const io::DescriptorSet& a, const io::DescriptorSet& b) {
  EXPECT_EQ(a.descriptor_size, b.descriptor_size);
  EXPECT_EQ(a.model, b.model);
  EXPECT_EQ(a.names, b.names);
  ASSERT_EQ(a.data.size(), b.data.size());
  EXPECT_EQ(0, std::memcmp(a.data.data(), b.data.data(), a.data.size() * sizeof(float)));
}

void expectFormatError(const std::string& bytes, const std::string& needle) {
  try {
    io::decodeDescriptorFile(bytes, "bad.desc");
    FAIL() << "no error for a file that should say '" << needle << "'";
  } catch (const FormatError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("bad.desc"), std::string::npos) << msg;
    EXPECT_NE(msg.find(needle), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << "one-line message expected";
  }
}

}  // namespace

TEST(DescriptorFile, BinaryRoundTripIsBitExact) {
  const auto set = makeSet(7, 256, 1);
  const TempDir scratch;
  const std::string& dir = scratch.path();
  io::writeDescriptorFile(dir + "/a.desc", set);
  expectSame(set, io::readDescriptorFile(dir + "/a.desc"));
}

TEST(DescriptorFile, PcdFormRoundTripsAndLoadsInPcl) {
  const auto set = makeSet(5, 256, 2);
  const TempDir scratch;
  const std::string& dir = scratch.path();
  io::writeDescriptorFile(dir + "/a.pcd", set, io::DescriptorFileFormat::kPcd);
  expectSame(set, io::readDescriptorFile(dir + "/a.pcd"));
  pcl::PointCloud<GlobalDescriptorSignature256> cloud;
  ASSERT_EQ(0, pcl::io::loadPCDFile(dir + "/a.pcd", cloud));
  ASSERT_EQ(cloud.size(), set.size());
  for (std::size_t i = 0; i < set.size(); ++i)
    for (int d = 0; d < 256; ++d) ASSERT_EQ(cloud[i].descriptor[d], set.row(i)[d]);
}

TEST(DescriptorFile, TextExportRoundTripsFloats) {
  const auto set = makeSet(3, 256, 3);
  std::ostringstream out;
  io::writeDescriptorText(out, set);
  std::istringstream in(out.str());
  std::string line;
  std::size_t row = 0;
  while (std::getline(in, line)) {
    ASSERT_LT(row, set.size());
    ASSERT_EQ(line.compare(0, set.names[row].size() + 1, set.names[row] + " "), 0) << line.substr(0, 40);
    std::istringstream nums(line.substr(set.names[row].size() + 1));
    for (int d = 0; d < 256; ++d) {
      std::string tok;
      ASSERT_TRUE(nums >> tok);
      EXPECT_EQ(std::strtof(tok.c_str(), nullptr), set.row(row)[d]);  // %.9g is exact for float32
    }
    std::string extra;
    EXPECT_FALSE(nums >> extra);
    ++row;
  }
  EXPECT_EQ(row, set.size());
}

TEST(DescriptorFile, RejectsTruncatedCorruptForeignAndNewerFiles) {
  const auto set = makeSet(4, 256, 4);
  const std::string bytes = io::encodeDescriptorFile(set, io::DescriptorFileFormat::kBinary);
  for (std::size_t cut : {std::size_t(3), std::size_t(20), std::size_t(60), bytes.size() / 2, bytes.size() - 1})
    expectFormatError(bytes.substr(0, cut), "truncated");
  std::string corrupt = bytes;
  corrupt[bytes.size() - 100] ^= 0x40;
  expectFormatError(corrupt, "checksum");
  std::string newer = bytes;
  newer[8] = 2;
  expectFormatError(newer, "unsupported");
  expectFormatError("hello world, not a descriptor", "not a pcl_hfl descriptor file");
  expectFormatError(bytes + "x", "unexpected bytes");

  const std::string pcd = io::encodeDescriptorFile(set, io::DescriptorFileFormat::kPcd);
  expectFormatError(pcd.substr(0, pcd.size() - 10), "truncated");
  std::string pcd_corrupt = pcd;
  pcd_corrupt[pcd.size() - 5] ^= 0x01;
  expectFormatError(pcd_corrupt, "checksum");
  // A PCD written by PCL itself carries no model identity: refused, not guessed.
  const TempDir scratch;
  const std::string& dir = scratch.path();
  pcl::io::savePCDFileBinary(dir + "/plain.pcd", io::toPointCloud(set));
  expectFormatError(io::readFile(dir + "/plain.pcd"), "--assume-model");
}

TEST(DescriptorFile, PlainPclDescriptorCloudsReadWithAnAssumedModel) {
  // What pcl::io::savePCDFile writes (ascii by default, or binary): accepted only with a model vouched for.
  const io::DescriptorSet set = makeSet(3, 256, 11);
  const TempDir scratch;
  io::DescriptorReadOptions options;
  options.assume_model = set.model;
  for (bool binary : {false, true}) {
    const std::string path = scratch / (binary ? "plain_binary.pcd" : "plain_ascii.pcd");
    ASSERT_EQ(0, pcl::io::savePCDFile(path, io::toPointCloud(set), binary));
    EXPECT_THROW(io::readDescriptorFile(path), FormatError);
    const io::DescriptorSet back = io::readDescriptorFile(path, options);
    ASSERT_EQ(back.size(), 3u);
    EXPECT_EQ(back.model, set.model);
    EXPECT_EQ(back.names[2], path + "#2");
    for (std::size_t i = 0; i < set.data.size(); ++i) ASSERT_FLOAT_EQ(back.data[i], set.data[i]) << binary << " " << i;
  }
  // One point (a GlobalDescriptorEstimation output) is named by its path; fromPointCloud + writeDescriptorFile is
  // the call that keeps the metadata.
  pcl::PointCloud<GlobalDescriptorSignature256> one = io::toPointCloud(set);
  one.resize(1);
  const std::string single = scratch / "single.pcd";
  ASSERT_EQ(0, pcl::io::savePCDFile(single, one));
  EXPECT_EQ(io::readDescriptorFile(single, options).names, std::vector<std::string>{single});
  io::writeDescriptorFile(scratch / "kept.pcd", io::fromPointCloud(one, {"scan7"}, set.model), io::DescriptorFileFormat::kPcd);
  EXPECT_EQ(io::readDescriptorFile(scratch / "kept.pcd").names, std::vector<std::string>{"scan7"});
  // A point cloud that is not a descriptor cloud stays refused.
  std::ofstream(scratch / "xyz.pcd") << "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\n"
                                        "HEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 3\n";
  EXPECT_THROW(io::readDescriptorFile(scratch / "xyz.pcd", options), FormatError);
}

TEST(DescriptorFile, ReadingSeveralFilesRefusesMixedModelsOrDims) {
  const TempDir scratch;
  const std::string& dir = scratch.path();
  io::writeDescriptorFile(dir + "/a.desc", makeSet(2, 256, 5));
  io::writeDescriptorFile(dir + "/b.desc", makeSet(2, 256, 6, "oxford"));
  io::writeDescriptorFile(dir + "/c.desc", makeSet(2, 128, 7));
  io::writeDescriptorFile(dir + "/d.desc", makeSet(3, 256, 8));
  EXPECT_EQ(io::readDescriptorFiles({dir + "/a.desc", dir + "/d.desc"}).size(), 5u);
  for (const char* other : {"/b.desc", "/c.desc"}) {
    try {
      io::readDescriptorFiles({dir + "/a.desc", dir + other});
      FAIL() << other;
    } catch (const InvalidInputError& e) {
      EXPECT_NE(std::string(e.what()).find(other), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("mismatch"), std::string::npos) << e.what();
    }
  }
}

TEST(DescriptorFile, IdentitiesCompareByTheirDigestsNotThePresetLabel) {
  // The default preset and the same config given as a file (preset "") are one model; the digests decide.
  const io::ModelIdentity implicit{"default", "cfgA", "wA", "normalise=bbox;depth=7;crop=30"};
  io::ModelIdentity by_file = implicit;
  by_file.preset.clear();
  EXPECT_EQ(implicit, by_file);
  by_file.weights_hash = "wB";
  EXPECT_NE(implicit, by_file);
  // Without a config digest only the label is left to tell models apart.
  const io::ModelIdentity bare_a{"cswp", "", "w", "p"}, bare_b{"oxford", "", "w", "p"};
  EXPECT_NE(bare_a, bare_b);
}

TEST(DescriptorFile, PrecisionIsPartOfTheIdentity) {
  const TempDir scratch;
  const std::string& dir = scratch.path();
  auto bf16 = makeSet(2, 256, 9);
  bf16.model.precision = "bf16";
  io::writeDescriptorFile(dir + "/bf16.desc", bf16);
  io::writeDescriptorFile(dir + "/fp32.desc", makeSet(2, 256, 10));
  EXPECT_EQ(io::readDescriptorFile(dir + "/bf16.desc").model.precision, "bf16");
  EXPECT_THROW(io::readDescriptorFiles({dir + "/fp32.desc", dir + "/bf16.desc"}), InvalidInputError);
  // Identities written before the field existed are float32 ones.
  const auto old = io::modelIdentityFromJson(
      nlohmann::json{{"preset", "cswp"}, {"config_hash", "c"}, {"weights_hash", "w"}, {"preprocessing", "p"}}, "old");
  EXPECT_EQ(old.precision, "fp32");
  EXPECT_EQ(io::modelIdentityFromJson(io::toJson(bf16.model), "new"), bf16.model);
}

TEST(PointTypes, SignaturePcdRoundTripThroughPcl) {
  pcl::PointCloud<GlobalDescriptorSignature256> cloud;
  cloud.resize(3);
  for (int i = 0; i < 3; ++i)
    for (int d = 0; d < 256; ++d) cloud[i].descriptor[d] = 0.001f * (i * 256 + d);
  const TempDir scratch;
  const std::string path = scratch / "sig.pcd";
  ASSERT_EQ(0, pcl::io::savePCDFileBinary(path, cloud));
  pcl::PointCloud<GlobalDescriptorSignature256> back;
  ASSERT_EQ(0, pcl::io::loadPCDFile(path, back));
  ASSERT_EQ(back.size(), 3u);
  for (int i = 0; i < 3; ++i)
    for (int d = 0; d < 256; ++d) EXPECT_EQ(back[i].descriptor[d], cloud[i].descriptor[d]);
  EXPECT_EQ(pcl::DefaultPointRepresentation<GlobalDescriptorSignature256>().getNumberOfDimensions(), 256);
}

TEST(PointTypes, KdTreeFlannUsesAll256Dimensions) {
  // Points differ only in dimension 200: a 3-dim representation would see them all as equal.
  pcl::PointCloud<GlobalDescriptorSignature256>::Ptr cloud(new pcl::PointCloud<GlobalDescriptorSignature256>);
  cloud->resize(10);
  for (int i = 0; i < 10; ++i) {
    for (int d = 0; d < 256; ++d) (*cloud)[i].descriptor[d] = 0.5f;
    (*cloud)[i].descriptor[200] = static_cast<float>(i);
  }
  pcl::KdTreeFLANN<GlobalDescriptorSignature256> tree;
  tree.setInputCloud(cloud);
  for (int target : {0, 3, 7, 9}) {
    GlobalDescriptorSignature256 q = (*cloud)[target];
    q.descriptor[200] += 0.2f;
    std::vector<int> idx(1);
    std::vector<float> dist(1);
    ASSERT_EQ(tree.nearestKSearch(q, 1, idx, dist), 1);
    EXPECT_EQ(idx[0], target);
    EXPECT_NEAR(dist[0], 0.04f, 1e-5f);
  }
}
