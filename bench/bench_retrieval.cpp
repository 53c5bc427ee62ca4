// SPDX-License-Identifier: BSD-3-Clause
// Retrieval figures (docs/retrieval.md): exact single-query latency, batched throughput, the int8 compressed mode's
// latency, recall against exact and memory, beside this machine's measured memory bandwidth and GEMM rate.
// Usage: bench_retrieval [single_db=100000] [large_db=1000000] [batch_queries=1000]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstdint>
#include <fstream>
#include <string>
#include <vector>

#include <sys/stat.h>
#include <unistd.h>

#include <omp.h>

#include <Eigen/Dense>

#include <pcl_hfl/retrieval/descriptor_index.h>

using namespace pcl_hfl;
using Clock = std::chrono::steady_clock;

namespace {

double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// Cheap reproducible unit vectors (a Gaussian is not needed for timing; queries below are near database rows).
void randomUnit(float* v, int dim, std::uint64_t& state) {
  double n = 0;
  for (int d = 0; d < dim; ++d) {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    v[d] = static_cast<float>(static_cast<std::int64_t>(state >> 11) * (1.0 / 9007199254740992.0) - 0.5);
    n += v[d] * v[d];
  }
  for (int d = 0; d < dim; ++d) v[d] = static_cast<float>(v[d] / std::sqrt(n));
}

io::DescriptorSet makeDatabase(std::size_t n, int dim) {
  io::DescriptorSet s;
  s.descriptor_size = dim;
  s.model = {"bench", "-", "-", "-"};
  s.names.resize(n);
  s.data.resize(n * dim);
  std::uint64_t state = 12345;
  for (std::size_t i = 0; i < n; ++i) {
    s.names[i] = std::to_string(i);
    randomUnit(s.data.data() + i * dim, dim, state);
  }
  return s;
}

// Queries = database rows plus noise of relative size `noise`, renormalized (a revisit of a known place).
std::vector<float> makeQueries(const io::DescriptorSet& db, std::size_t nq, float noise) {
  std::vector<float> q(nq * db.descriptor_size), e(db.descriptor_size);
  std::uint64_t state = 777;
  for (std::size_t i = 0; i < nq; ++i) {
    const std::size_t row = (i * 7919u) % db.size();
    randomUnit(e.data(), db.descriptor_size, state);
    double n = 0;
    for (int d = 0; d < db.descriptor_size; ++d) n += (q[i * db.descriptor_size + d] = db.row(row)[d] + noise * e[d]) * q[i * db.descriptor_size + d];
    for (int d = 0; d < db.descriptor_size; ++d) q[i * db.descriptor_size + d] = static_cast<float>(q[i * db.descriptor_size + d] / std::sqrt(n));
  }
  return q;
}

double fileBytes(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 ? static_cast<double>(st.st_size) : 0.0;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// Integer sums vectorise without -ffast-math; a float/double reduction would measure the add latency instead.
double memoryBandwidthGBs() {
  const std::size_t n = std::size_t(1) << 27;  // 1 GiB of 64-bit words
  std::vector<std::uint64_t> a(n, 1u);
  double best = 0;
  for (int rep = 0; rep < 3; ++rep) {
    const auto t = Clock::now();
    std::uint64_t s = 0;
#pragma omp parallel for simd reduction(+ : s)
    for (std::ptrdiff_t i = 0; i < static_cast<std::ptrdiff_t>(n); ++i) s += a[i];
    const double sec = since(t);
    if (s != n) std::printf("(checksum %llu)\n", static_cast<unsigned long long>(s));
    best = std::max(best, n * sizeof(std::uint64_t) / sec / 1e9);
  }
  return best;
}

// Resident set size now (VmRSS), bytes.
double residentBytes() {
  std::ifstream status("/proc/self/status");
  std::string key;
  while (status >> key) {
    if (key == "VmRSS:") {
      double kib = 0;
      status >> kib;
      return kib * 1024;
    }
    status.ignore(1 << 12, '\n');
  }
  return 0;
}

// Latency (median ms) and recall@1 against `exact` of single int8 queries.
std::pair<double, double> int8Figures(const retrieval::DescriptorIndex& index, const std::vector<float>& q,
                                      const std::vector<std::vector<retrieval::Match>>& exact, int k) {
  const int dim = index.getDescriptorSize();
  std::vector<double> ms;
  std::size_t agree = 0;
  for (std::size_t i = 0; i < exact.size(); ++i) {
    const auto t = Clock::now();
    const auto r = index.search(q.data() + i * dim, k);
    ms.push_back(since(t) * 1e3);
    agree += r.at(0).id == exact[i].at(0).id;
  }
  return {median(ms), static_cast<double>(agree) / exact.size()};
}

double gemmGflops() {
  Eigen::MatrixXf a = Eigen::MatrixXf::Random(256, 1 << 16);
  pcl_hfl::io::DescriptorSet s;
  s.descriptor_size = 256;
  s.model = {"gemm", "-", "-", "-"};
  s.names.resize(a.cols());
  for (Eigen::Index i = 0; i < a.cols(); ++i) s.names[i] = std::to_string(i);
  s.data.assign(a.data(), a.data() + a.size());
  retrieval::DescriptorIndex idx;
  idx.add(s);
  const std::vector<float> q(512 * 256, 0.1f);
  idx.search(q.data(), 512, 1);
  const auto t = Clock::now();
  idx.search(q.data(), 512, 1);
  return 2.0 * 256 * 512 * a.cols() / since(t) / 1e9;  // includes selection: a lower bound on GEMM
}

}  // namespace

int main(int argc, char** argv) {
  const std::size_t n_single = argc > 1 ? std::strtoull(argv[1], nullptr, 10) : 100000;
  const std::size_t n_large = argc > 2 ? std::strtoull(argv[2], nullptr, 10) : 1000000;
  const std::size_t n_batch = argc > 3 ? std::strtoull(argv[3], nullptr, 10) : 1000;
  const int dim = 256, k = 25;
  std::printf("threads (OpenMP): %d\n", omp_get_max_threads());
  const double bandwidth = memoryBandwidthGBs();
  std::printf("memory read bandwidth: %.2f GB/s\n", bandwidth);
  std::printf("exact batched search rate (512 queries x 65536, GEMM + selection): %.1f GFLOP/s\n", gemmGflops());

  {
    const auto db = makeDatabase(n_single, dim);
    retrieval::DescriptorIndex index;
    index.add(db);
    const auto q = makeQueries(db, 30, 0.3f);
    index.search(q.data(), k);
    std::vector<double> ms;
    for (std::size_t i = 0; i < 30; ++i) {
      const auto t = Clock::now();
      index.search(q.data() + i * dim, k);
      ms.push_back(since(t) * 1e3);
    }
    std::printf("exact top-%d, one query vs %zu: median %.2f ms (data %.0f MB: %.2f ms at the measured bandwidth)\n",
                k, n_single, median(ms), n_single * dim * 4 / 1e6, n_single * dim * 4 / bandwidth / 1e6);

    // FLANN structures: building them vs loading the one a saved index stores (.hfli version 2).
    char dir[] = "/tmp/bench_retrieval_XXXXXX";
    if (!mkdtemp(dir)) return 1;
    const std::string path = std::string(dir) + "/flann.hfli";
    index.save(path);
    const double rows_bytes = static_cast<double>(fileBytes(path));
    for (auto mode : {retrieval::SearchMode::kKdTree, retrieval::SearchMode::kKMeans}) {
      retrieval::IndexParams p;
      p.mode = mode;
      index.setParams(p);
      const auto tb = Clock::now();
      index.buildSearchStructure();
      const double build = since(tb);
      index.save(path);
      const auto tl = Clock::now();
      const auto loaded = retrieval::DescriptorIndex::load(path);
      loaded.buildSearchStructure();
      const double load = since(tl);
      std::printf("%s over %zu: build %.2f s, load of the saved index (structure included) %.2f s, structure %.1f MB\n",
                  retrieval::toString(mode), n_single, build, load, (fileBytes(path) - rows_bytes) / 1e6);
    }
    std::remove(path.c_str());
    rmdir(dir);
  }

  const auto db = makeDatabase(n_large, dim);
  retrieval::DescriptorIndex index;
  index.add(db);
  {
    const auto q = makeQueries(db, n_batch, 0.3f);
    const auto t = Clock::now();
    const auto r = index.search(q.data(), n_batch, k);
    const double sec = since(t);
    std::printf("exact top-%d, %zu batched queries vs %zu: %.2f s = %.1f queries/s\n", k, n_batch, n_large, sec,
                n_batch / sec);
  }
  {
    const std::size_t nq = 200;
    const auto q = makeQueries(db, nq, 0.3f);
    const auto exact = index.searchExact(q.data(), nq, 1);
    retrieval::IndexParams p;
    p.mode = retrieval::SearchMode::kInt8;
    index.setParams(p);
    const auto tb = Clock::now();
    index.buildSearchStructure();
    const double build = since(tb);
    const auto [ms, recall] = int8Figures(index, q, exact, k);
    std::printf("int8 top-%d (rerank %d), one query vs %zu: median %.2f ms (codes %.0f MB: %.2f ms at the measured "
                "bandwidth); recall@1 vs exact %.4f (%zu queries); encode %.2f s; built in memory: %.0f heap bytes/descriptor "
                "(float32 rows included)\n",
                k, p.rerank, n_large, ms, n_large * dim / 1e6, n_large * dim / bandwidth / 1e6, recall, nq, build,
                static_cast<double>(index.memoryBytes()) / n_large);

    // A saved index loaded for querying keeps its float32 rows in the file mapping: measure what stays resident.
    char dir[] = "/tmp/bench_retrieval_XXXXXX";
    if (!mkdtemp(dir)) return 1;
    const std::string path = std::string(dir) + "/map.hfli";
    index.save(path);
    const double rss_before = residentBytes();
    const auto tl = Clock::now();
    const auto loaded = retrieval::DescriptorIndex::load(path);
    const double load_s = since(tl);
    const auto [loaded_ms, loaded_recall] = int8Figures(loaded, q, exact, k);
    const double rss_per_descriptor = (residentBytes() - rss_before) / n_large;
    std::printf("int8 index loaded from disk: load+encode %.2f s, one query median %.2f ms, recall@1 %.4f; memory "
                "%.0f bytes/descriptor resident (RSS growth; heap count %.0f: codes 256 + scale 4 + norm 4 + "
                "names/positions; float32 rows stay in the page cache)\n",
                load_s, loaded_ms, loaded_recall, rss_per_descriptor,
                static_cast<double>(loaded.memoryBytes()) / n_large);
    std::remove(path.c_str());
    rmdir(dir);
  }
  return 0;
}
