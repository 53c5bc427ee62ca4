// SPDX-License-Identifier: BSD-3-Clause
// Writes the seed corpora of the fuzz targets into DIR/<target>/: small valid files of every form each reader takes,
// written by the library itself (and PCL for the clouds). scripts/fuzz.sh adds the small files of ../shared.
// Usage: fuzz_seeds DIR
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>

#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <sqlite3.h>

#include <pcl_hfl/datasets/official_pickles.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/retrieval/descriptor_index.h>

#include "io/torch_archive.h"
#include "model/network_weights.h"
#include "model/state_dict.h"
#include "fuzz_weights.h"
#include "io/zip_archive.h"

namespace fs = std::filesystem;
using namespace pcl_hfl;

namespace {

pcl::PointCloud<pcl::PointXYZI> smallCloud(int n, bool organised) {
  std::mt19937 rng(static_cast<unsigned>(n));
  std::uniform_real_distribution<float> u(-20.0f, 20.0f);
  pcl::PointCloud<pcl::PointXYZI> c;
  for (int i = 0; i < n; ++i) c.push_back(pcl::PointXYZI(u(rng), u(rng), u(rng), static_cast<float>(i)));
  if (organised) {
    c.width = static_cast<std::uint32_t>(n / 4);
    c.height = 4;
    c[1].x = std::numeric_limits<float>::quiet_NaN();
  }
  return c;
}

io::DescriptorSet smallSet(std::size_t n, int dim) {
  io::DescriptorSet s;
  s.descriptor_size = dim;
  s.model = {"cs-wild-places", "0123456789abcdef", "fedcba9876543210", "normalise=none;coords=cartesian;depth=7"};
  std::mt19937 rng(static_cast<unsigned>(n * 31 + dim));
  std::normal_distribution<float> g;
  std::vector<float> v(static_cast<std::size_t>(dim));
  for (std::size_t i = 0; i < n; ++i) {
    for (auto& x : v) x = g(rng);
    s.append("run1/" + std::to_string(100000 + i) + ".pcd", v.data());
  }
  return s;
}

io::PickleValue smallStateDict() {
  io::PickleValue sd = io::PickleValue::dict(true);
  const float w[6] = {0.5f, -1.0f, 2.0f, 0.0f, 1e-3f, 3.0f};
  const std::int64_t steps[2] = {7, 8};
  sd.toDict().set("backbone.weight", io::NdArray::fromBytes(io::ScalarType::kFloat32, {2, 3}, w, sizeof(w)));
  sd.toDict().set("backbone.steps", io::NdArray::fromBytes(io::ScalarType::kInt64, {2}, steps, sizeof(steps)));
  io::PickleValue top = io::PickleValue::dict();
  top.toDict().set("epoch", 3);
  top.toDict().set("model_state_dict", sd);
  top.toDict().set("best_avg_AR_1", 87.5);
  top.toDict().set("history", io::PickleValue::list({io::PickleValue::tuple({1, "a", true}), io::PickleValue()}));
  return top;
}

// ROS messages as recorders write them: ROS 1 (packed little-endian, header.seq) or CDR (encapsulation header, each
// value aligned to its size after it, either byte order).
class MessageWriter {
 public:
  MessageWriter(bool cdr, bool big) : cdr_(cdr), big_(big) {
    if (cdr) out_ = {'\0', big ? '\0' : '\1', '\0', '\0'};
  }
  template <typename T>
  void put(T v) {
    if (cdr_)
      while ((out_.size() - 4) % sizeof(T)) out_.push_back('\0');
    char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    if (big_) std::reverse(b, b + sizeof(T));
    out_.append(b, sizeof(T));
  }
  void string(const std::string& s) {
    put<std::uint32_t>(static_cast<std::uint32_t>(s.size() + (cdr_ ? 1 : 0)));
    out_ += s;
    if (cdr_) out_.push_back('\0');
  }
  void header(std::uint32_t sec, std::uint32_t nsec, const std::string& frame) {
    if (!cdr_) put<std::uint32_t>(7);  // seq
    put<std::uint32_t>(sec);
    put<std::uint32_t>(nsec);
    string(frame);
  }
  void pose(double x, double y, double z, double yaw) {
    for (double v : {x, y, z, 0.0, 0.0, std::sin(yaw / 2), std::cos(yaw / 2)}) put<double>(v);
  }
  const std::string& bytes() const { return out_; }

 private:
  bool cdr_, big_;
  std::string out_;
};

// 2 x 2 organised, x y z intensity (float32), ring (uint16), t (uint32 ns), one NaN point; big-endian data when big.
std::string pointCloud2(bool cdr, bool big) {
  MessageWriter m(cdr, big);
  m.header(1700000000, 5000, "lidar");
  m.put<std::uint32_t>(2);
  m.put<std::uint32_t>(2);
  const struct { const char* name; std::uint32_t offset; std::uint8_t type; } fields[] = {
      {"x", 0, 7}, {"y", 4, 7}, {"z", 8, 7}, {"intensity", 12, 7}, {"ring", 16, 4}, {"t", 20, 6}};
  m.put<std::uint32_t>(6);
  for (const auto& f : fields) {
    m.string(f.name);
    m.put<std::uint32_t>(f.offset);
    m.put<std::uint8_t>(f.type);
    m.put<std::uint32_t>(1);
  }
  m.put<std::uint8_t>(big);
  m.put<std::uint32_t>(24);
  m.put<std::uint32_t>(48);
  MessageWriter data(false, big);  // the point records: no alignment, the cloud's byte order
  for (int i = 0; i < 4; ++i) {
    data.put<float>(i == 2 ? std::nanf("") : 1.5f * i);
    data.put<float>(-2.0f);
    data.put<float>(0.5f);
    data.put<float>(10.0f * i);
    data.put<std::uint16_t>(static_cast<std::uint16_t>(i / 2));
    data.put<std::uint32_t>(static_cast<std::uint32_t>(i * 1000000));
  }
  m.put<std::uint32_t>(static_cast<std::uint32_t>(data.bytes().size()));
  return m.bytes() + data.bytes() + '\0';  // is_dense: a byte, no alignment
}

std::string odometry(bool cdr, bool big) {
  MessageWriter m(cdr, big);
  m.header(1700000000, 0, "map");
  m.string("base_link");
  m.pose(1.0, -2.0, 0.5, 0.3);
  for (int i = 0; i < 36 + 6 + 36; ++i) m.put<double>(0.0);
  return m.bytes();
}

std::string tfMessage(bool cdr, bool big) {
  MessageWriter m(cdr, big);
  m.put<std::uint32_t>(2);
  m.header(1700000000, 0, "map");
  m.string("base_link");
  m.pose(1.0, 2.0, 0.0, 1.0);
  m.header(1700000000, 0, "base_link");
  m.string("lidar");
  m.pose(0.3, 0.0, 1.2, 0.5);
  return m.bytes();
}

// A ROS 2 bag of the sqlite3 storage with one message of each type.
void writeDb3(const std::string& path) {
  std::remove(path.c_str());
  sqlite3* db = nullptr;
  sqlite3_open(path.c_str(), &db);
  sqlite3_exec(db,
               "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
               "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);"
               "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, "
               "data BLOB NOT NULL);"
               "INSERT INTO topics VALUES(1, '/points', 'sensor_msgs/msg/PointCloud2', 'cdr', '');"
               "INSERT INTO topics VALUES(2, '/odom', 'nav_msgs/msg/Odometry', 'cdr', '');"
               "INSERT INTO topics VALUES(3, '/tf', 'tf2_msgs/msg/TFMessage', 'cdr', '');",
               nullptr, nullptr, nullptr);
  const std::string messages[] = {pointCloud2(true, false), odometry(true, false), tfMessage(true, true)};
  sqlite3_stmt* insert = nullptr;
  sqlite3_prepare_v2(db, "INSERT INTO messages(topic_id, timestamp, data) VALUES(?, ?, ?)", -1, &insert, nullptr);
  for (int i = 0; i < 3; ++i) {
    sqlite3_bind_int(insert, 1, i + 1);
    sqlite3_bind_int64(insert, 2, 1700000000000000000LL + i);
    sqlite3_bind_blob(insert, 3, messages[i].data(), static_cast<int>(messages[i].size()), SQLITE_TRANSIENT);
    sqlite3_step(insert);
    sqlite3_reset(insert);
  }
  sqlite3_finalize(insert);
  sqlite3_close(db);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: fuzz_seeds DIR\n";
    return 2;
  }
  const fs::path dir = argv[1];
  for (const char* t : {"pcd", "descriptor_file", "index", "torch_archive", "unpickle", "positions", "manifest",
                        "pose_files", "official_pickles", "model_config", "weights", "ros_messages", "ros2_bag"})
    fs::create_directories(dir / t);
  const auto at = [&](const char* target, const std::string& name) { return (dir / target / name).string(); };

  const auto cloud = smallCloud(40, false), organised = smallCloud(40, true);
  pcl::io::savePCDFileASCII(at("pcd", "ascii.pcd"), cloud);
  pcl::io::savePCDFileBinary(at("pcd", "binary.pcd"), cloud);
  pcl::io::savePCDFileBinaryCompressed(at("pcd", "compressed.pcd"), cloud);
  pcl::io::savePCDFileBinary(at("pcd", "organised.pcd"), organised);
  pcl::io::savePCDFileBinaryCompressed(at("pcd", "organised_compressed.pcd"), organised);
  pcl::PointCloud<pcl::PointXYZ> xyz;
  pcl::copyPointCloud(cloud, xyz);
  pcl::io::savePCDFileASCII(at("pcd", "xyz_ascii.pcd"), xyz);
  io::writeFileAtomically(at("pcd", "v05_double.pcd"),
                          "# .PCD v.5\nVERSION .5\nFIELDS x y z rgb\nSIZE 8 8 8 4\nTYPE F F F U\nCOUNT 1 1 1 1\n"
                          "WIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA ascii\n1 2 3 4\nnan 0 1 5\n-1e5 2.5 3e-3 6\n");

  for (const std::size_t n : {0, 1, 5}) {
    io::writeDescriptorFile(at("descriptor_file", "set" + std::to_string(n) + ".desc"), smallSet(n, 8));
    io::writeDescriptorFile(at("descriptor_file", "set" + std::to_string(n) + ".desc.pcd"), smallSet(n, 8),
                            io::DescriptorFileFormat::kPcd);
  }
  for (const auto mode : {retrieval::SearchMode::kExact, retrieval::SearchMode::kKdTree, retrieval::SearchMode::kKMeans,
                          retrieval::SearchMode::kInt8}) {
    retrieval::DescriptorIndex index;
    retrieval::IndexParams p;
    p.mode = mode;
    p.kdtree_trees = 2;
    p.kmeans_branching = 3;
    index.setParams(p);
    index.add(smallSet(12, 8));
    index.setPosition(1, {5.0, 6.0, 7.0, true});
    index.setPosition(2, {-1.0, 2.0, 0.0, false});
    index.save(at("index", std::string(retrieval::toString(mode)) + ".hfli"));
  }
  retrieval::DescriptorIndex empty(8, smallSet(0, 8).model);
  empty.save(at("index", "empty.hfli"));
  // The faiss section (FAISS's own serialisation behind checkFaissStructure): IVF-Flat, HNSW, OPQ + IVF-PQ, and an
  // IVF-PQ whose lists a load leaves in the file's mapping.
  const std::pair<const char*, const char*> faiss_seeds[] = {
      {"faiss_ivf_flat", "IVF2,Flat"}, {"faiss_hnsw", "HNSW4"}, {"faiss_opq_ivfpq", "OPQ2,IVF4,PQ2x4"},
      {"faiss_ivfpq_on_disk", "IVF4,PQ2x4"}};
  for (const auto& [name, structure] : faiss_seeds) {
    retrieval::DescriptorIndex index;
    retrieval::IndexParams p;
    p.mode = retrieval::SearchMode::kFaiss;
    p.faiss = structure;
    p.on_disk = std::string(name).find("on_disk") != std::string::npos;
    index.setParams(p);
    index.add(smallSet(std::string(structure).find("PQ") != std::string::npos ? 300 : 12, 8));
    index.setPosition(1, {5.0, 6.0, 7.0, true});
    index.save(at("index", std::string(name) + ".hfli"));
  }

  io::saveTorchArchive(at("torch_archive", "checkpoint.ckpt"), smallStateDict());
  io::saveTorchArchive(at("torch_archive", "state_dict.pth"), smallStateDict().toDict().find("model_state_dict")[0]);
  for (const char* archive : {"checkpoint.ckpt", "state_dict.pth"}) {
    const std::string pickled = io::ZipArchiveReader(at("torch_archive", archive)).read("data.pkl");
    io::writeFileAtomically(at("unpickle", std::string(archive) + ".pkl"), pickled);
  }

  // The fuzz network's random weights, as a .pth and inside a training checkpoint.
  const auto weights = model::NetworkWeights::random(pcl_hfl_fuzz::fuzzNetwork(), 1).toStateDict();
  model::writeStateDict(at("weights", "random.pth"), weights);
  io::PickleValue checkpoint = io::PickleValue::dict();
  checkpoint.toDict().set("epoch", 1);
  checkpoint.toDict().set("model_state_dict", model::stateDictToPickle(weights));
  io::saveTorchArchive(at("weights", "random.ckpt"), checkpoint);

  io::writeFileAtomically(at("positions", "plain.csv"), "run1/a.pcd,1.5,2\nrun1/b.pcd,-3,4e2,5\n# comment\n\n");
  io::writeFileAtomically(at("positions", "header.csv"),
                          "name,x,y,z,run,time,location\nq1,8,7,1,r2,10.5,Venman\nq2,9,6,,r2,11,Venman\n");
  io::writeFileAtomically(at("pose_files", "kitti.txt"), "1 0 0 0 0 1 0 0 0 0 1 0\n0 -1 0 2 1 0 0 3 0 0 1 4\n");
  io::writeFileAtomically(at("pose_files", "traj.tum"),
                          "# t tx ty tz qx qy qz qw\n1597042001.25 1 2 3 0 0 0.7071068 0.7071068\n");
  io::writeFileAtomically(at("pose_files", "poses.csv"), "name,x,y,z,qx,qy,qz,qw\n000000.pcd,1,2,3,0,0,0,1\n");
  io::writeFileAtomically(at("pose_files", "manifest.csv"), "file,x,y,z,qx,qy,qz,qw\na.pcd,1,2,3,0,0,0,1\n");
  io::writeFileAtomically(at("manifest", "plain.csv"), "scans/000001.pcd,1,2\n/abs/000002.pcd,3,4,5\n");
  io::writeFileAtomically(at("manifest", "header.csv"), "file,x,y,z,run,split\na.pcd,1,2,3,r1,train\nb.pcd,4,5,,r2,val\n");
  std::vector<datasets::EvaluationSet> sets(2);
  for (int m = 0; m < 2; ++m)
    for (int i = 0; i < 3; ++i) {
      datasets::EvaluationElement e;
      e.query = "run" + std::to_string(m) + "/" + std::to_string(i) + ".pcd";
      e.northing = 10.0 * i + m;
      e.easting = -2.5 * i;
      if (m == 1) e.true_neighbours[0] = {i, (i + 1) % 3};
      sets[static_cast<std::size_t>(m)].push_back(e);
    }
  datasets::writeEvaluationPickle(at("official_pickles", "evaluation_query.pickle"), sets);
  std::vector<datasets::OfficialTrainingTuple> tuples(4);
  for (int i = 0; i < 4; ++i) {
    auto& t = tuples[static_cast<std::size_t>(i)];
    t.id = i;
    t.timestamp = 1000000 * i;
    t.rel_scan_filepath = "run0/" + std::to_string(i) + ".pcd";
    t.positives = {i ^ 1};
    t.non_negatives = {std::min(i, i ^ 1), std::max(i, i ^ 1)};
    t.northing = i / 2 * 20.0;
    t.easting = 1.0;
  }
  datasets::writeTrainingPickle(at("official_pickles", "training_queries.pickle"), tuples);
  io::writeFileAtomically(at("model_config", "minimal.cfg"), "[MODEL]\nchannels=16,32\nfeature_size=32\n"
                                                             "[INFERENCE]\noctree_depth=7\nnormalize_points=True\n");
  // fuzz_ros_messages: the first byte picks the serialisation (bit 0: CDR) and the type (PointCloud2, Odometry, TF).
  for (int type = 0; type < 3; ++type)
    for (int form = 0; form < 3; ++form) {  // ROS 1, CDR little-endian, CDR big-endian
      const bool cdr = form > 0, big = form == 2;
      const std::string body = type == 0 ? pointCloud2(cdr, big) : type == 1 ? odometry(cdr, big) : tfMessage(cdr, big);
      const char selector = static_cast<char>((type << 1) | (cdr ? 1 : 0));
      io::writeFileAtomically(at("ros_messages", std::to_string(type) + "_" + std::to_string(form) + ".msg"),
                              std::string(1, selector) + body);
    }
  writeDb3(at("ros2_bag", "bag_0.db3"));
  return 0;
}
