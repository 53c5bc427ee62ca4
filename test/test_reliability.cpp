// SPDX-License-Identifier: BSD-3-Clause
// The failures a black-box fuzz of the tools found (docs/reliability.md), each reproduced through the public readers
// or the built tools; then concurrency (two appends to one index) and SIGKILL at random moments of index writes and
// training checkpoints.
#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>
#include <zlib.h>

#include <gtest/gtest.h>

#include <pcl/io/pcd_io.h>

#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/retrieval/descriptor_index.h>
#include <pcl_hfl/retrieval/positions.h>

#include "io/pickle.h"
#include "io/torch_archive.h"
#include "synthetic_scenes.h"

extern char** environ;

namespace fs = std::filesystem;
using namespace pcl_hfl;
using pcl_hfl_test::TempDir;

namespace {

const std::string kBin = PCL_HFL_BINARY_DIR;

std::string quote(const std::string& s) { return "'" + s + "'"; }

struct Result {
  int status = -1;  ///< exit code, or 128 + signal
  std::string out, err;
  std::size_t errLineCount() const { return static_cast<std::size_t>(std::count(err.begin(), err.end(), '\n')); }
};

/** Runs a shell command line with stdout and stderr captured. */
Result run(const TempDir& tmp, const std::string& cmd) {
  const std::string o = tmp / ".stdout", e = tmp / ".stderr";
  const int raw = std::system((cmd + " >" + quote(o) + " 2>" + quote(e)).c_str());
  Result r;
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : 128 + WTERMSIG(raw);
  r.out = io::readFile(o);
  r.err = io::readFile(e);
  return r;
}

/** Starts a command line in the background (its output discarded); returns its pid. */
pid_t spawn(const std::string& cmd) {
  const std::string line = "exec " + cmd + " >/dev/null 2>&1";
  const char* argv[] = {"/bin/sh", "-c", line.c_str(), nullptr};
  pid_t pid = 0;
  if (::posix_spawn(&pid, "/bin/sh", nullptr, nullptr, const_cast<char**>(argv), environ) != 0) return -1;
  return pid;
}

int waitFor(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {}
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

bool toolsBuilt(std::initializer_list<const char*> tools) {
  for (const char* t : tools)
    if (!pcl_hfl_test::pathExists(kBin + "/" + t)) return false;
  return true;
}
#define REQUIRE_TOOLS(...)                                                                    \
  do {                                                                                        \
    if (!toolsBuilt({__VA_ARGS__})) GTEST_SKIP() << "the tools are not built in " << kBin;    \
  } while (0)

io::ModelIdentity someModel() { return {"cswp", "c1", "w1", "p1"}; }

io::DescriptorSet randomSet(std::size_t n, const std::string& prefix, unsigned seed = 1, int dim = 256) {
  io::DescriptorSet s;
  s.descriptor_size = dim;
  s.model = someModel();
  std::mt19937 rng(seed);
  std::normal_distribution<float> g;
  std::vector<float> v(static_cast<std::size_t>(dim));
  for (std::size_t i = 0; i < n; ++i) {
    for (auto& x : v) x = g(rng);
    s.append(prefix + std::to_string(i), v.data());
  }
  return s;
}

std::uint32_t crcOf(const std::string& bytes, std::size_t size) {
  return static_cast<std::uint32_t>(::crc32(0, reinterpret_cast<const Bytef*>(bytes.data()), static_cast<uInt>(size)));
}

/** Rewrites the trailing CRC-32 of a .desc or .hfli image, as a crafted file would carry it. */
void fixTrailingCrc(std::string& bytes) {
  const std::uint32_t crc = crcOf(bytes, bytes.size() - 4);
  std::memcpy(&bytes[bytes.size() - 4], &crc, 4);
}

/** A binary .desc image written field by field (the library's writer refuses what some tests need to read). */
std::string rawDescFile(const std::vector<std::string>& names, const std::vector<float>& values, std::uint32_t dim) {
  std::string b("PHFLDESC", 8);
  const auto put = [&b](const auto v) { b.append(reinterpret_cast<const char*>(&v), sizeof(v)); };
  const auto str = [&](const std::string& s) {
    put(static_cast<std::uint32_t>(s.size()));
    b += s;
  };
  put(std::uint32_t(1));
  put(dim);
  put(static_cast<std::uint64_t>(names.size()));
  str(R"({"model":{"preset":"cswp","config_hash":"c1","weights_hash":"w1","preprocessing":"p1"}})");
  for (const auto& n : names) str(n);
  b.append(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(float));
  put(std::uint32_t(0));
  fixTrailingCrc(b);
  return b;
}

/** Offset and length of the FLANN structure section of a version-2 .hfli image (docs/retrieval.md). */
std::pair<std::size_t, std::uint64_t> flannSection(const std::string& hfli) {
  std::size_t pos = 8 + 4;
  std::uint32_t dim;
  std::uint64_t count;
  std::memcpy(&dim, &hfli[pos], 4);
  std::memcpy(&count, &hfli[pos + 4], 8);
  pos += 12;
  const auto skipString = [&] {
    std::uint32_t n;
    std::memcpy(&n, &hfli[pos], 4);
    pos += 4 + n;
  };
  skipString();  // metadata
  for (std::uint64_t i = 0; i < count; ++i) skipString();
  pos += count * 25;
  pos = (pos + 63) / 64 * 64 + count * dim * 4;
  std::uint64_t length;
  std::memcpy(&length, &hfli[pos], 8);
  return {pos, length};
}

std::size_t peakRssBytes() {
  rusage u{};
  ::getrusage(RUSAGE_SELF, &u);
  return static_cast<std::size_t>(u.ru_maxrss) * 1024;
}

std::string formatErrorOf(const std::function<void()>& read) {
  try {
    read();
  } catch (const FormatError& e) {
    return e.what();
  }
  return "(no FormatError)";
}

/** Whether a checkpoint is being written in \p dir (its temporary exists). */
bool writing(const std::string& dir) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.path().filename().string().find(".ckpt.tmp.") != std::string::npos) return true;
  return false;
}

/** The tools of the pipeline on a tiny model with seeded random weights. */
class ReliabilityTools : public ::testing::Test {
 protected:
  void SetUp() override {
    REQUIRE_TOOLS("pcl_hfl_describe", "pcl_hfl_index", "pcl_hfl_query", "pcl_hfl_eval");
    model_ = pcl_hfl_test::tinyModel(tmp_);
    model_args_ = "--threads 1 --normalize --model-config " + quote(model_.config_path) +
                  (model_.weights_path.empty() ? " --random-weights --seed 3" : " --weights " + quote(model_.weights_path));
  }
  Result tool(const std::string& name, const std::string& args) const { return run(tmp_, kBin + "/" + name + " " + args); }
  Result describe(const std::string& args) const { return tool("pcl_hfl_describe", "-q " + model_args_ + " " + args); }
  std::string cloud(const std::string& name, unsigned seed = 1) const {
    const std::string path = tmp_ / name;
    pcl_hfl_test::writeScenePcd(path, seed, 400);
    return path;
  }

  TempDir tmp_;
  pcl_hfl_test::TinyModel model_;
  std::string model_args_;
};

}  // namespace

// ---- 1. A FLANN structure 8 bytes short (its length and the CRC fixed up) crashed the tools (exit 134).
TEST(Reliability, ShortenedFlannStructureIsOneErrorLineNotACrash) {
  REQUIRE_TOOLS("pcl_hfl_index", "pcl_hfl_query");
  const TempDir tmp;
  for (const char* mode : {"kdtree", "kmeans"}) {
    SCOPED_TRACE(mode);
    io::writeDescriptorFile(tmp / "db.desc", randomSet(300, "db"));
    io::writeDescriptorFile(tmp / "q.desc", randomSet(2, "q", 7));
    ASSERT_EQ(run(tmp, kBin + "/pcl_hfl_index --mode " + mode + " -o " + quote(tmp / "map.hfli") + " " +
                           quote(tmp / "db.desc")).status, 0);
    std::string bytes = io::readFile(tmp / "map.hfli");
    const auto [at, length] = flannSection(bytes);
    ASSERT_GT(length, 8u);
    const std::uint64_t shorter = length - 8;
    bytes.erase(at + 8 + shorter, 8);
    std::memcpy(&bytes[at], &shorter, 8);
    fixTrailingCrc(bytes);
    io::writeFileAtomically(tmp / "short.hfli", bytes);
    for (const std::string& args : std::vector<std::string>{
             "pcl_hfl_index --info " + quote(tmp / "short.hfli"),
             "pcl_hfl_query -i " + quote(tmp / "short.hfli") + " " + quote(tmp / "q.desc")}) {
      const Result r = run(tmp, kBin + "/" + args);
      EXPECT_EQ(r.status, 1) << args << "\n" << r.err;
      EXPECT_EQ(r.errLineCount(), 1u) << r.err;
      EXPECT_NE(r.err.find("short.hfli"), std::string::npos) << r.err;
      EXPECT_NE(r.err.find("search structure"), std::string::npos) << r.err;
    }
  }
}

// ---- 2. An index of a .desc with no descriptor was written with a wrong CRC.
TEST(Reliability, EmptyDescriptorFileGivesAnIndexTheToolsReadBack) {
  REQUIRE_TOOLS("pcl_hfl_index", "pcl_hfl_query");
  const TempDir tmp;
  io::writeDescriptorFile(tmp / "e.desc", randomSet(0, "none"));
  io::writeDescriptorFile(tmp / "q.desc", randomSet(1, "q"));
  for (const char* mode : {"exact", "kdtree", "kmeans", "int8"}) {
    SCOPED_TRACE(mode);
    const Result built = run(tmp, kBin + "/pcl_hfl_index --mode " + std::string(mode) + " -o " + quote(tmp / "e.hfli") +
                                      " " + quote(tmp / "e.desc"));
    ASSERT_EQ(built.status, 0) << built.err;
    EXPECT_EQ(retrieval::DescriptorIndex::load(tmp / "e.hfli").size(), 0u);
    const Result info = run(tmp, kBin + "/pcl_hfl_index --info " + quote(tmp / "e.hfli"));
    EXPECT_EQ(info.status, 0) << info.err;
    EXPECT_NE(info.out.find("descriptors\t0"), std::string::npos) << info.out;
    const Result q = run(tmp, kBin + "/pcl_hfl_query -i " + quote(tmp / "e.hfli") + " " + quote(tmp / "q.desc"));
    EXPECT_EQ(q.status, 0) << q.err;
    EXPECT_EQ(q.out, "query\trank\tname\tdistance\tx\ty\tz\n");
  }
}

// ---- 3. Outputs that overwrite their input.
TEST_F(ReliabilityTools, AnOutputThatIsAnInputIsRefused) {
  const std::string pcd = cloud("in.pcd");
  const std::string pcd_bytes = io::readFile(pcd);
  Result r = describe(quote(pcd) + " " + quote(pcd));
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("refusing to overwrite"), std::string::npos) << r.err;
  EXPECT_EQ(io::readFile(pcd), pcd_bytes);

  ASSERT_EQ(describe(quote(pcd) + " " + quote(tmp_ / "db.desc")).status, 0);
  const std::string desc_bytes = io::readFile(tmp_ / "db.desc");
  fs::create_hard_link(tmp_ / "db.desc", tmp_ / "link.desc");  // another name of the same file
  for (const std::string out : {"db.desc", "link.desc"}) {
    r = tool("pcl_hfl_index", "-o " + quote(tmp_ / out) + " " + quote(tmp_ / "db.desc"));
    EXPECT_EQ(r.status, 2) << out << ": " << r.err;
    EXPECT_EQ(r.errLineCount(), 1u) << r.err;
  }
  EXPECT_EQ(io::readFile(tmp_ / "db.desc"), desc_bytes);

  ASSERT_EQ(tool("pcl_hfl_index", "-o " + quote(tmp_ / "map.hfli") + " " + quote(tmp_ / "db.desc")).status, 0);
  const std::string map_bytes = io::readFile(tmp_ / "map.hfli");
  r = tool("pcl_hfl_query", "-i " + quote(tmp_ / "map.hfli") + " -o " + quote(tmp_ / "map.hfli") + " " +
                                quote(tmp_ / "db.desc"));
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_EQ(io::readFile(tmp_ / "map.hfli"), map_bytes);
  r = tool("pcl_hfl_eval", "--database " + quote(tmp_ / "db.desc") + " --queries " + quote(tmp_ / "db.desc") +
                               " --metadata " + quote(tmp_ / "db.desc") + " --csv " + quote(tmp_ / "db.desc"));
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_EQ(io::readFile(tmp_ / "db.desc"), desc_bytes);

  // Where replacing is the point, it still works.
  const std::string other = cloud("other.pcd", 2);
  ASSERT_EQ(describe(quote(other) + " " + quote(tmp_ / "other.desc")).status, 0);
  r = tool("pcl_hfl_index", "--base " + quote(tmp_ / "map.hfli") + " -o " + quote(tmp_ / "map.hfli") + " " +
                                quote(tmp_ / "other.desc"));
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(retrieval::DescriptorIndex::load(tmp_ / "map.hfli").size(), 2u);
}

// ---- 4. Memory allocated on a header's word.
TEST(Reliability, PcdPointClaimsAreCheckedAgainstTheFileSize) {
  const TempDir tmp;
  const std::string header = "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n";
  const std::size_t rss_before = peakRssBytes();
  for (const std::string points : {"300000000", "2147483648"}) {
    SCOPED_TRACE(points);
    for (const std::string data : {"ascii", "binary", "binary_compressed"}) {
      const std::string path = tmp / ("claim_" + data + ".pcd");
      io::writeFileAtomically(path, header + "WIDTH " + points + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " +
                                        points + "\nDATA " + data + "\n1 2 3\n4 5 6\n");
      const std::string what = formatErrorOf([&] { io::loadPointsPCD(path); });
      EXPECT_NE(what.find(path), std::string::npos) << what;
      EXPECT_TRUE(what.find("truncated") != std::string::npos || what.find("exceeds") != std::string::npos ||
                  what.find("LZF") != std::string::npos)
          << what;
    }
  }
  // Refused before anything of the claimed size was allocated (300M points of 12 bytes would be 3.6 GB).
  EXPECT_LT(peakRssBytes() - rss_before, std::size_t(256) << 20);
}

// ---- 5. Temporaries of killed runs were never removed, not even by --resume.
TEST_F(ReliabilityTools, TemporariesOfKilledRunsAreRemovedByTheNextRun) {
  const pid_t gone = spawn("true");
  ASSERT_GT(gone, 0);
  waitFor(gone);  // a writer that no longer runs
  const std::string dead = "." + std::string("tmp.") + std::to_string(gone) + ".20";
  const std::string live = ".tmp." + std::to_string(::getpid()) + ".3";  // this process still runs
  fs::create_directories(tmp_ / "out");
  const std::vector<std::string> clouds = {cloud("000020.pcd"), cloud("000021.pcd", 2)};
  for (const std::string& f : std::vector<std::string>{"out/000020.desc" + dead, "out/000021.desc" + live, "map.hfli" + dead})
    std::ofstream(tmp_ / f) << "partial";
  std::ofstream(tmp_ / "out/notes.tmp.txt") << "not a temporary";
  Result r = describe("--resume " + quote(clouds[0]) + " " + quote(clouds[1]) + " " + quote(tmp_ / "out"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_FALSE(fs::exists(tmp_ / ("out/000020.desc" + dead)));
  EXPECT_TRUE(fs::exists(tmp_ / ("out/000021.desc" + live)));
  EXPECT_TRUE(fs::exists(tmp_ / "out/notes.tmp.txt"));
  r = tool("pcl_hfl_index", "-o " + quote(tmp_ / "map.hfli") + " " + quote(tmp_ / "out/000020.desc"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_FALSE(fs::exists(tmp_ / ("map.hfli" + dead)));
}

// ---- 6. Non-finite descriptors were accepted.
TEST(Reliability, NonFiniteDescriptorsAreRefusedWhenWrittenAndRead) {
  REQUIRE_TOOLS("pcl_hfl_index", "pcl_hfl_query");
  const TempDir tmp;
  for (const float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity()}) {
    io::DescriptorSet set = randomSet(3, "d");
    set.data[256 + 17] = bad;
    EXPECT_THROW(io::writeDescriptorFile(tmp / "w.desc", set), InvalidInputError);
    EXPECT_FALSE(fs::exists(tmp / "w.desc"));
    EXPECT_THROW(io::writeDescriptorFile(tmp / "w.pcd", set, io::DescriptorFileFormat::kPcd), InvalidInputError);
    io::writeFileAtomically(tmp / "nan.desc", rawDescFile(set.names, set.data, 256));
    const std::string what = formatErrorOf([&] { io::readDescriptorFile(tmp / "nan.desc"); });
    EXPECT_NE(what.find("nan.desc"), std::string::npos) << what;
    EXPECT_NE(what.find("'d1'"), std::string::npos) << what;
    const Result r = run(tmp, kBin + "/pcl_hfl_index -o " + quote(tmp / "m.hfli") + " " + quote(tmp / "nan.desc"));
    EXPECT_EQ(r.status, 1) << r.err;
    EXPECT_EQ(r.errLineCount(), 1u) << r.err;
    EXPECT_FALSE(fs::exists(tmp / "m.hfli"));
  }
  // An index file holding a NaN row (CRC fixed up) is refused too, and so are NaN queries.
  io::writeDescriptorFile(tmp / "ok.desc", randomSet(3, "d"));
  ASSERT_EQ(run(tmp, kBin + "/pcl_hfl_index -o " + quote(tmp / "m.hfli") + " " + quote(tmp / "ok.desc")).status, 0);
  std::string hfli = io::readFile(tmp / "m.hfli");
  const std::size_t rows = flannSection(hfli).first - 3 * 256 * 4;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(&hfli[rows + 4 * 300], &nan, 4);
  fixTrailingCrc(hfli);
  io::writeFileAtomically(tmp / "nan.hfli", hfli);
  EXPECT_NE(formatErrorOf([&] { retrieval::DescriptorIndex::load(tmp / "nan.hfli"); }).find("NaN"), std::string::npos);
  const Result q = run(tmp, kBin + "/pcl_hfl_query -i " + quote(tmp / "m.hfli") + " " + quote(tmp / "nan.desc"));
  EXPECT_EQ(q.status, 1) << q.err;
  EXPECT_EQ(q.out, "");
}

// ---- 7. An ascii PCD whose COUNT line disagrees with the values per line was misread silently.
TEST(Reliability, AsciiPcdWithTheWrongValueCountIsRefused) {
  const TempDir tmp;
  std::string ascii = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 2 1 1\nWIDTH 3\nHEIGHT 1\n"
                      "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n0.1 0.2 0.3\n1 2 3\n4 5 6\n";
  io::writeFileAtomically(tmp / "count.pcd", ascii);
  std::string what = formatErrorOf([&] { io::loadPointsPCD(tmp / "count.pcd"); });
  EXPECT_NE(what.find("line 11"), std::string::npos) << what;
  EXPECT_NE(what.find("3 values"), std::string::npos) << what;
  // Fewer data lines than POINTS (PCL kept zero points for the missing ones).
  io::writeFileAtomically(tmp / "few.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 5\n"
                                           "HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 5\nDATA ascii\n1 2 3\n4 5 6\n");
  EXPECT_NE(formatErrorOf([&] { io::loadPointsPCD(tmp / "few.pcd"); }).find("few.pcd"), std::string::npos);
  // A vertical tab splits values for a stream but not for PCL, so the two readers counted different points (the
  // CI fuzz pass of 2026-12-17): refused by both, naming the line.
  io::writeFileAtomically(tmp / "vt.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\n"
                                          "HEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3\nnan 0\v1\n");
  what = formatErrorOf([&] { io::loadPointsPCD(tmp / "vt.pcd"); });
  EXPECT_NE(what.find("line 11"), std::string::npos) << what;
  EXPECT_NE(what.find("vertical tab"), std::string::npos) << what;
  const auto ignore = [](const std::vector<Eigen::Vector3d>&) {};
  what = formatErrorOf([&] { io::streamPointsPCD(tmp / "vt.pcd", 1024, ignore); });
  EXPECT_NE(what.find("line 11"), std::string::npos) << what;
  if (!pcl_hfl_test::sharedDir().empty()) {  // the bunny of the report
    const std::string bunny = pcl_hfl_test::sharedDir() + "/data/pcd_samples/pcl_test/bunny.pcd";
    if (pcl_hfl_test::pathExists(bunny)) {
      std::string b = io::readFile(bunny);
      const std::size_t at = b.find("COUNT 1 1 1");
      ASSERT_NE(at, std::string::npos);
      b.replace(at, 11, "COUNT 2 1 1");
      io::writeFileAtomically(tmp / "bunny.pcd", b);
      EXPECT_NE(formatErrorOf([&] { io::loadPointsPCD(tmp / "bunny.pcd"); }).find("values"), std::string::npos);
    }
  }
}

// ---- 8. Messages: the file, the line or offset, the reason, under 200 characters.
TEST(Reliability, ReaderMessagesNameTheFileAndStayShort) {
  const TempDir tmp;
  const auto check = [](const std::string& what, const std::string& file, const std::string& expected) {
    EXPECT_NE(what.find(file), std::string::npos) << what;
    EXPECT_NE(what.find(expected), std::string::npos) << what;
    EXPECT_LT(what.size(), 200u) << what;
  };
  io::writeFileAtomically(tmp / "huge.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
                                            "WIDTH 99999999999999999999999\nHEIGHT 1\nPOINTS 99999999999999999999999\n"
                                            "DATA ascii\n1 2 3\n");
  check(formatErrorOf([&] { io::loadPointsPCD(tmp / "huge.pcd"); }), "huge.pcd", "POINTS");
  // LZF data that does not decompress.
  pcl::PointCloud<pcl::PointXYZ> c = pcl_hfl_test::toPclCloud(pcl_hfl_test::syntheticScene(1, 500));
  pcl::io::savePCDFileBinaryCompressed(tmp / "lzf.pcd", c);
  std::string lzf = io::readFile(tmp / "lzf.pcd");
  const std::size_t data = lzf.find("DATA binary_compressed\n") + 23 + 8;
  for (std::size_t i = data; i < data + 40; ++i) lzf[i] = static_cast<char>(0xff);  // references before the start
  io::writeFileAtomically(tmp / "lzf.pcd", lzf);
  check(formatErrorOf([&] { io::loadPointsPCD(tmp / "lzf.pcd"); }), "lzf.pcd", "LZF");
  // An ascii value that is not a number.
  io::writeFileAtomically(tmp / "word.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\n"
                                            "HEIGHT 1\nPOINTS 1\nDATA ascii\n1 two 3\n");
  check(formatErrorOf([&] { io::loadPointsPCD(tmp / "word.pcd"); }), "word.pcd", "line 10");
  // A 10 MB number in the positions CSV.
  io::writeFileAtomically(tmp / "pos.csv", "a,1,2\nb," + std::string(10 << 20, '7') + "x,3\n");
  check(formatErrorOf([&] { retrieval::readPositionsCsv(tmp / "pos.csv"); }), "pos.csv:2", "not a finite number");
  io::writeFileAtomically(tmp / "m.csv", "file,x,y\na.pcd,1," + std::string(10 << 20, '7') + "x\n");
  check(formatErrorOf([&] { datasets::DatasetManifest::fromCsv(tmp / "m.csv"); }), "m.csv:2", "not a finite number");
}

// ---- 9. Names with control characters broke the TSV rows.
TEST(Reliability, NamesWithControlCharactersAreRefused) {
  REQUIRE_TOOLS("pcl_hfl_index");
  const TempDir tmp;
  for (const std::string& name : std::vector<std::string>{"a\nb", "a\tb", "a\rb", "\xff", std::string(5000, 'n'), ""}) {
    io::DescriptorSet set = randomSet(1, "ok");
    set.names[0] = name;
    EXPECT_THROW(io::writeDescriptorFile(tmp / "w.desc", set), InvalidInputError);
    io::writeFileAtomically(tmp / "bad.desc", rawDescFile(set.names, set.data, 256));
    EXPECT_NE(formatErrorOf([&] { io::readDescriptorFile(tmp / "bad.desc"); }).find("name"), std::string::npos);
    const Result r = run(tmp, kBin + "/pcl_hfl_index -o " + quote(tmp / "m.hfli") + " " + quote(tmp / "bad.desc"));
    EXPECT_EQ(r.status, 1);
    EXPECT_EQ(r.errLineCount(), 1u) << r.err;
    EXPECT_LT(r.err.size(), 200u) << r.err;
  }
  io::writeFileAtomically(tmp / "pos.csv", "a\tb,1,2\n");
  EXPECT_NE(formatErrorOf([&] { retrieval::readPositionsCsv(tmp / "pos.csv"); }).find("pos.csv:1"), std::string::npos);
}

// ---- 10. Readers that disagreed.
TEST(Reliability, PositionsAndManifestFollowTheSameRules) {
  const TempDir tmp;
  for (const std::string value : {"nan", "inf", "-inf", "1e999"}) {
    io::writeFileAtomically(tmp / "pos.csv", "a,1,2\nb," + value + ",3\n");
    EXPECT_NE(formatErrorOf([&] { retrieval::readPositionsCsv(tmp / "pos.csv"); }).find("pos.csv:2"), std::string::npos)
        << value;
    io::writeFileAtomically(tmp / "m.csv", "a.pcd,1,2\nb.pcd," + value + ",3\n");
    EXPECT_NE(formatErrorOf([&] { datasets::DatasetManifest::fromCsv(tmp / "m.csv"); }).find("m.csv:2"), std::string::npos)
        << value;
  }
  io::writeFileAtomically(tmp / "pos.csv", "name,x,y,x\na,1,2,3\n");
  EXPECT_NE(formatErrorOf([&] { retrieval::readPositionsCsv(tmp / "pos.csv"); }).find("twice"), std::string::npos);
  io::writeFileAtomically(tmp / "m.csv", "file,x,y,y\na.pcd,1,2,3\n");
  EXPECT_NE(formatErrorOf([&] { datasets::DatasetManifest::fromCsv(tmp / "m.csv"); }).find("twice"), std::string::npos);
  // More fields than columns.
  io::writeFileAtomically(tmp / "pos.csv", "a,1,2,3,4\n");
  EXPECT_NE(formatErrorOf([&] { retrieval::readPositionsCsv(tmp / "pos.csv"); }).find("pos.csv:1"), std::string::npos);
  io::writeFileAtomically(tmp / "m.csv", "a.pcd,1,2,3,4\n");
  EXPECT_NE(formatErrorOf([&] { datasets::DatasetManifest::fromCsv(tmp / "m.csv"); }).find("m.csv:1"), std::string::npos);
}

TEST_F(ReliabilityTools, ACloudGivenTwiceIsRefusedBeforeItMakesADatabaseTheIndexRefuses) {
  const std::string pcd = cloud("a.pcd");
  const Result r = describe("--combine " + quote(pcd) + " " + quote(pcd) + " " + quote(tmp_ / "db.desc"));
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("twice"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(tmp_ / "db.desc"));
  // A .desc holding one name twice is refused by every reader, as the index refuses it.
  io::DescriptorSet set = randomSet(2, "n");
  set.names[1] = set.names[0];
  EXPECT_THROW(io::writeDescriptorFile(tmp_ / "dup.desc", set), InvalidInputError);
  io::writeFileAtomically(tmp_ / "dup.desc", rawDescFile(set.names, set.data, 256));
  EXPECT_NE(formatErrorOf([&] { io::readDescriptorFile(tmp_ / "dup.desc"); }).find("duplicate"), std::string::npos);
}

// ---- Concurrency: two processes appending to one index at once.
TEST(Reliability, ConcurrentAppendsToOneIndexLoseNoDescriptor) {
  REQUIRE_TOOLS("pcl_hfl_index");
  const TempDir tmp;
  io::writeDescriptorFile(tmp / "base.desc", randomSet(1, "base"));
  const std::string map = quote(tmp / "map.hfli");
  ASSERT_EQ(run(tmp, kBin + "/pcl_hfl_index -o " + map + " " + quote(tmp / "base.desc")).status, 0);
  constexpr int kRounds = 6;
  constexpr std::size_t kPerFile = 5000;  // large enough for the two appends to overlap
  std::size_t expected = 1;
  for (int round = 0; round < kRounds; ++round) {
    std::vector<pid_t> pids;
    for (const char* who : {"a", "b"}) {
      const std::string file = tmp / (who + std::to_string(round) + ".desc");
      io::writeDescriptorFile(file, randomSet(kPerFile, who + std::to_string(round) + "_", round));
      pids.push_back(spawn(kBin + "/pcl_hfl_index --base " + map + " -o " + map + " " + quote(file)));
    }
    for (pid_t p : pids) EXPECT_EQ(waitFor(p), 0);
    expected += 2 * kPerFile;
    ASSERT_EQ(retrieval::DescriptorIndex::load(tmp / "map.hfli").size(), expected) << "round " << round;
  }
}

// ---- SIGKILL at random moments of an index write leaves the old index or the new one.
TEST(Reliability, KilledIndexWritesLeaveTheOldOrTheNewIndex) {
  REQUIRE_TOOLS("pcl_hfl_index");
  const TempDir tmp;
  io::writeDescriptorFile(tmp / "base.desc", randomSet(30000, "base"));
  const std::string map = tmp / "map.hfli";
  ASSERT_EQ(run(tmp, kBin + "/pcl_hfl_index --mode kdtree -o " + quote(map) + " " + quote(tmp / "base.desc")).status, 0);
  std::size_t size = 30000;
  std::mt19937 rng(5);
  double clean_seconds = 0.0;
  int killed = 0, inside_writes = 0;
  for (int i = 0; i < 16; ++i) {
    const std::string add = tmp / ("add" + std::to_string(i) + ".desc");
    io::writeDescriptorFile(add, randomSet(10, "add" + std::to_string(i) + "_", i));
    const std::string cmd = kBin + "/pcl_hfl_index --base " + quote(map) + " -o " + quote(map) + " " + quote(add);
    const auto t0 = std::chrono::steady_clock::now();
    const pid_t pid = spawn(cmd);
    if (i > 0) {  // the first run measures how long one takes; the others are killed somewhere inside
      if (i % 2 == 0) {
        // Even runs: as soon as the write's temporary appears (or after two clean runs' time), so that kills land
        // inside the write and not only before or after it.
        const auto start = std::chrono::steady_clock::now();
        for (bool seen = false; !seen;) {
          for (const auto& e : fs::directory_iterator(tmp.path()))
            seen = seen || e.path().filename().string().find(".tmp.") != std::string::npos;
          if (std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() > 2 * clean_seconds) break;
          if (!seen) std::this_thread::sleep_for(std::chrono::microseconds(200));
        }
      } else {
        std::this_thread::sleep_for(std::chrono::duration<double>(
            std::uniform_real_distribution<double>(0.0, 1.1)(rng) * clean_seconds));
      }
      ::kill(pid, SIGKILL);
    }
    const int status = waitFor(pid);
    if (i == 0) clean_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    killed += status == 128 + SIGKILL;
    // A killed write leaves its temporary (the next run removes it).
    bool temporary = false;
    for (const auto& e : fs::directory_iterator(tmp.path()))
      temporary = temporary || e.path().filename().string().find(".tmp.") != std::string::npos;
    inside_writes += status == 128 + SIGKILL && temporary;
    retrieval::DescriptorIndex index;
    ASSERT_NO_THROW(index = retrieval::DescriptorIndex::load(map)) << "after run " << i;
    ASSERT_TRUE(index.size() == size || index.size() == size + 10) << index.size() << " after run " << i;
    size = index.size();
  }
  std::cerr << "note: " << killed << " of 15 index runs were killed, " << inside_writes << " inside the write\n";
  EXPECT_GT(inside_writes, 0) << "no kill landed inside an index write";
  // The next complete run removes what the killed ones left behind.
  io::writeDescriptorFile(tmp / "last.desc", randomSet(1, "last"));
  ASSERT_EQ(run(tmp, kBin + "/pcl_hfl_index --base " + quote(map) + " -o " + quote(map) + " " + quote(tmp / "last.desc")).status, 0);
  for (const auto& e : fs::directory_iterator(tmp.path()))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
}

// ---- SIGKILL at random moments of training leaves every checkpoint complete.
TEST(Reliability, KilledTrainingLeavesCompleteCheckpoints) {
  REQUIRE_TOOLS("pcl_hfl_train");
  const TempDir tmp;
  datasets::DatasetManifest m;
  for (int i = 0; i < 16; ++i) {
    datasets::ManifestEntry e;
    e.file = tmp / ("c" + std::to_string(i) + ".pcd");
    pcl_hfl_test::writeScenePcd(e.file, static_cast<unsigned>(i / 2), 300);  // pairs of one place
    e.x = 10.0 * (i / 2);
    e.split = i >= 12 ? "val" : "train";
    m.entries.push_back(e);
  }
  m.writeCsv(tmp / "manifest.csv");
  const std::string cmd = kBin + "/pcl_hfl_train --model-config " + quote(std::string(PCL_HFL_SOURCE_DIR) +
                          "/share/training/compact.cfg") + " --manifest " + quote(tmp / "manifest.csv") +
                          " --batch-size 4 --batch-split-size 4 --warmup-epochs 1 --pos-dist 5 --neg-dist 20 "
                          "--eval-dist 5 --val-every 1 --save-every 1 --threads 1 --quiet --output-dir " +
                          quote(tmp / "run");
  // A clean run of two epochs says how long a run takes; the killed runs go on from its latest checkpoint.
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(run(tmp, cmd + " --epochs 2").status, 0);
  const double clean_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::mt19937 rng(11);
  int checkpoints_seen = 0, inside_writes = 0;
  for (int i = 0; i < 6; ++i) {
    const pid_t pid = spawn(cmd + " --epochs 1000 --resume " + quote(tmp / "run/latest.ckpt"));
    // Odd kills land anywhere; even ones inside a checkpoint write, a few milliseconds after its temporary appears.
    const auto start = std::chrono::steady_clock::now();
    const double anywhere = std::uniform_real_distribution<double>(0.3, 1.2)(rng) * clean_seconds;
    for (;;) {
      const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (i % 2 == 1 ? t >= anywhere : writing(tmp / "run") || t >= 5 * clean_seconds) break;
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(std::uniform_int_distribution<int>(0, 5)(rng)));
    ::kill(pid, SIGKILL);
    waitFor(pid);
    for (const auto& e : fs::directory_iterator(tmp / "run")) {
      const std::string name = e.path().filename().string();
      inside_writes += name.find(".ckpt.tmp.") != std::string::npos;  // killed while writing this checkpoint
      if (name.size() < 5 || name.substr(name.size() - 5) != ".ckpt") continue;
      ++checkpoints_seen;
      EXPECT_NO_THROW(io::loadTorchArchive(e.path().string())) << name << " after kill " << i;
    }
  }
  EXPECT_GT(checkpoints_seen, 0);
  std::cerr << "note: " << inside_writes << " of 6 kills left a checkpoint temporary (killed inside a write)\n";
  EXPECT_GT(inside_writes, 0) << "no kill landed inside a checkpoint write";
}

// ---- Found by the fuzz targets (docs/reliability.md, "Fuzzing").
// streamPointsPCD sized its binary read buffer by the chunk size times the point size: a 123-byte header claiming
// a point of 8 MB made the tiled map's 2^20-point chunks ask for 8.8 TB (std::bad_alloc left the reader).
TEST(Reliability, StreamedPcdBuffersAreBoundedByTheFileNotTheChunkSize) {
  const TempDir tmp;
  const std::size_t rss_before = peakRssBytes();
  for (const std::size_t points : {0, 1}) {
    SCOPED_TRACE(points);
    const std::size_t wide = 65536;  // values of the field w: a point of 12 + 8 * 65536 bytes
    std::string file = "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z w\nSIZE 4 4 4 8\nTYPE F F F F\nCOUNT 1 1 1 " +
                       std::to_string(wide) + "\nWIDTH " + std::to_string(points) + "\nHEIGHT 1\nPOINTS " +
                       std::to_string(points) + "\nDATA binary\n";
    const float xyz[3] = {1.5f, -2.0f, 3.25f};
    for (std::size_t i = 0; i < points; ++i) {
      file.append(reinterpret_cast<const char*>(xyz), sizeof(xyz));
      file.append(8 * wide, '\0');
    }
    const std::string path = tmp / "wide.pcd";
    io::writeFileAtomically(path, file);
    std::vector<Eigen::Vector3d> seen;
    std::size_t n = 0;
    ASSERT_NO_THROW(n = io::streamPointsPCD(path, std::size_t(1) << 20, [&](const std::vector<Eigen::Vector3d>& chunk) {
      seen.insert(seen.end(), chunk.begin(), chunk.end());
    }));
    EXPECT_EQ(n, points);
    ASSERT_EQ(seen.size(), points);
    if (points == 1) {
      EXPECT_EQ(seen[0], Eigen::Vector3d(1.5, -2.0, 3.25));
      EXPECT_EQ(io::loadPointsPCD(path).points.rows(), 1);  // the loader reads the same file
    }
  }
  EXPECT_LT(peakRssBytes() - rss_before, std::size_t(256) << 20);
}

// The pickle reader echoed a forbidden global's name whole: a 150-byte module name made a 206-character message.
// Every name, key and class a pickle or zip file supplies is clipped in messages, as the other readers' text is.
TEST(Reliability, PickleMessagesClipTheNamesTheFileSupplies) {
  const std::string module = "torch" + std::string(150, '\xff') + "x";
  for (const std::string& global : {module + "\n_rebuild_tensor_v2\n", std::string("os\n") + std::string(300, 's') + "\n"}) {
    const std::string pickle = std::string("\x80\x02") + "c" + global + ".";
    std::string what;
    try {
      io::unpickle(pickle.data(), pickle.size(), "state.pkl");
    } catch (const FormatError& e) {
      what = e.what();
    }
    EXPECT_NE(what.find("'state.pkl'"), std::string::npos) << what;
    EXPECT_NE(what.find("forbidden global"), std::string::npos) << what;
    EXPECT_LT(what.size(), 200u) << what;
  }
}

// PCL reads header lines on after DATA while they are empty, comments or keys: a second header at the start of binary
// data (the CI fuzz pass of 2026-12-17) made PCL read 3 points and the streaming reader 40.
TEST(Reliability, AHeaderContinuedAfterDataIsRefusedByBothReaders) {
  const TempDir tmp;
  const std::string header =
      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 4\nHEIGHT 1\nPOINTS 4\nDATA binary\n";
  const auto pad = [](std::string data) {  // 4 points of 3 floats
    const float one = 1.0f;
    while (data.size() < 48) data.append(reinterpret_cast<const char*>(&one), sizeof(one));
    return data.substr(0, 48);
  };
  const std::string path = tmp / "continued.pcd";
  io::writeFileAtomically(path, header + pad("\n# a comment\nFIELDS x y z rgb\n"));
  const std::string loaded = formatErrorOf([&] { io::loadPointsPCD(path); });
  const std::string streamed = formatErrorOf([&] { io::streamPointsPCD(path, 16, [](const auto&) {}); });
  EXPECT_NE(loaded.find("line 11, after DATA, starts with FIELDS"), std::string::npos) << loaded;
  EXPECT_EQ(streamed, loaded);
  // Binary data that only looks like empty lines and a comment is data: both readers read the same points.
  io::writeFileAtomically(path, header + pad("\n\n#abcd\n"));  // two floats, then 1.0s
  std::vector<Eigen::Vector3d> seen;
  io::streamPointsPCD(path, 16,
                      [&](const std::vector<Eigen::Vector3d>& c) { seen.insert(seen.end(), c.begin(), c.end()); });
  io::PcdReadOptions bit_exact;
  bit_exact.recentre_threshold = std::numeric_limits<double>::infinity();
  const auto cloud = io::loadPointsPCD(path, bit_exact);
  ASSERT_EQ(cloud.points.rows(), 4);
  ASSERT_EQ(seen.size(), 4u);
  for (int i = 0; i < 4; ++i)
    for (int d = 0; d < 3; ++d) EXPECT_EQ(static_cast<float>(seen[i][d]), cloud.points(i, d)) << i << " " << d;
  EXPECT_EQ(cloud.points(3, 2), 1.0f);
}

// A header repeating FIELDS after SIZE and TYPE (found by fuzz_pcd, comparing the loader with the streaming reader):
// PCL resets the field types at the second FIELDS and read the doubles as floats, the streaming reader as doubles.
// Keys given twice, and FIELDS, SIZE, TYPE, COUNT out of that order (which PCL refuses), are refused by both.
TEST(Reliability, PcdHeadersWithRepeatedOrMisorderedKeysAreRefusedByBothReaders) {
  const TempDir tmp;
  const double xyz[3] = {1.5, -2.0, 3.25};
  const std::string data(reinterpret_cast<const char*>(xyz), sizeof(xyz));
  const std::string tail = "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n";
  const std::vector<std::pair<std::string, std::string>> headers = {
      {"FIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nFIELDS x y z\nCOUNT 1 1 1\n", "repeats FIELDS"},
      {"FIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\n", "repeats WIDTH"},
      {"SIZE 8 8 8\nFIELDS x y z\nTYPE F F F\nCOUNT 1 1 1\n", "SIZE (line 2) comes before FIELDS"},
      {"FIELDS x y z\nTYPE F F F\nSIZE 8 8 8\nCOUNT 1 1 1\n", "TYPE (line 3) comes before SIZE"},
      {"FIELDS x y z\nSIZE 8 8 8\nCOUNT 1 1 1\nTYPE F F F\n", "COUNT (line 4) comes before TYPE"}};
  for (const auto& [fields, reason] : headers) {
    SCOPED_TRACE(reason);
    const std::string path = tmp / "header.pcd";
    io::writeFileAtomically(path, "VERSION 0.7\n" + fields + tail + data);
    const std::string loaded = formatErrorOf([&] { io::loadPointsPCD(path); });
    const std::string streamed = formatErrorOf([&] { io::streamPointsPCD(path, 16, [](const auto&) {}); });
    EXPECT_NE(loaded.find(reason), std::string::npos) << loaded;
    EXPECT_EQ(streamed, loaded);
  }
  // The canonical order still reads, the same through both readers.
  const std::string path = tmp / "good.pcd";
  io::writeFileAtomically(path, "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\n" + tail + data);
  std::vector<Eigen::Vector3d> seen;
  io::streamPointsPCD(path, 16, [&](const std::vector<Eigen::Vector3d>& c) { seen.insert(seen.end(), c.begin(), c.end()); });
  ASSERT_EQ(seen.size(), 1u);
  EXPECT_EQ(seen[0], Eigen::Vector3d(1.5, -2.0, 3.25));
  const auto cloud = io::loadPointsPCD(path);
  ASSERT_EQ(cloud.points.rows(), 1);
  EXPECT_EQ(cloud.points(0, 0), 1.5f);
  EXPECT_EQ(cloud.points(0, 2), 3.25f);
}

// ---- fuzz_index (CI, 2026-12-18): a k-means leaf whose cluster size exceeds its point list made FLANN's search read
// past the list (ASan heap-buffer-overflow). The fuzzer's input, its trailing CRC fixed up as a crafted file would be.
TEST(Reliability, KMeansLeafClaimingMorePointsThanItListsIsRefused) {
  const TempDir tmp;
  std::string bytes = io::readFile(std::string(PCL_HFL_SOURCE_DIR) + "/test/data/fuzz_index_kmeans_leaf_size.hfli");
  fixTrailingCrc(bytes);
  io::writeFileAtomically(tmp / "leaf.hfli", bytes);
  const std::string err = formatErrorOf([&] { retrieval::DescriptorIndex::load(tmp / "leaf.hfli"); });
  EXPECT_NE(err.find("search structure"), std::string::npos) << err;
  EXPECT_NE(err.find("claims"), std::string::npos) << err;
}

// ---- fuzz_torch_archive (CI, 2026-12-18): a deflated record declaring 4 GB from a few hundred compressed bytes made
// the reader allocate the 4 GB before inflating (libFuzzer out-of-memory). The fuzzer's input, unchanged.
TEST(Reliability, DeflatedRecordClaimingMoreThanDeflateCanGiveIsRefused) {
  const std::string path = std::string(PCL_HFL_SOURCE_DIR) + "/test/data/fuzz_torch_archive_inflate_size.pt";
  const std::string err = formatErrorOf([&] { io::loadTorchArchive(path); });
  EXPECT_NE(err.find("claims"), std::string::npos) << err;
  EXPECT_NE(err.find("compressed"), std::string::npos) << err;
}

// ---- fuzz_torch_archive (CI, 2026-12-23): a stored record (data.pkl) whose directory entry claimed ~3 GB was
// allocated before its extent was checked against the file (libFuzzer out-of-memory). Every record a torch archive
// reads through the directory is checked before its size is trusted.
TEST(Reliability, StoredRecordClaimingMoreThanTheFileIsRefusedBeforeItIsAllocated) {
  const TempDir tmp;
  const char zeros[8] = {};
  io::PickleValue dict = io::PickleValue::dict();
  dict.toDict().set("weight", io::NdArray::fromBytes(io::ScalarType::kFloat32, {2}, zeros, sizeof zeros));
  io::saveTorchArchive(tmp / "ok.pt", dict);
  ASSERT_NO_THROW(io::loadTorchArchive(tmp / "ok.pt"));
  const std::size_t rss_before = peakRssBytes();  // a string of the claimed size is written through: 3 GB of RSS
  for (const std::string record : {"archive/data.pkl", "archive/data/0"}) {
    SCOPED_TRACE(record);
    std::string bytes = io::readFile(tmp / "ok.pt");
    const std::size_t cd = bytes.find("PK\x01\x02");
    ASSERT_NE(cd, std::string::npos);
    std::size_t at = bytes.find(record, cd);
    ASSERT_NE(at, std::string::npos);
    at -= 46;  // the central header the name follows
    ASSERT_EQ(bytes.compare(at, 4, "PK\x01\x02"), 0);
    const std::uint32_t claim = 2986344448u;  // the fuzzer's claim, rounded to whole float32 elements
    std::memcpy(&bytes[at + 20], &claim, 4);  // compressed size
    std::memcpy(&bytes[at + 24], &claim, 4);  // uncompressed size
    io::writeFileAtomically(tmp / "claims.pt", bytes);
    const std::string err = formatErrorOf([&] { io::loadTorchArchive(tmp / "claims.pt"); });
    EXPECT_NE(err.find("extends past the end of the file"), std::string::npos) << err;
  }
  EXPECT_LT(peakRssBytes() - rss_before, std::size_t(256) << 20);
}
