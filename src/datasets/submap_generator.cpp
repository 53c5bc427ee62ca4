// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/datasets/submap_generator.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <unordered_map>
#include <vector>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/filters/cloth_simulation.h>
#include <pcl_hfl/filters/pointnetvlad_normalization_core.h>
#include <pcl_hfl/filters/voxel_downsample_core.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/io/pcd_writer.h>
#include <pcl_hfl/threading.h>

namespace pcl_hfl {
namespace datasets {
namespace {

namespace fs = std::filesystem;

// Tiles are bucketed into square cells of this size, so a submap visits only the cells under its disc.
constexpr double kTileCell = 10.0;

/** A scan or a tile as the submaps read it: points in its own frame, its pose, and (tiles) a cell index. */
struct InputCloud {
  PointMatrix points;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  // map_T_input
  double cell = 0.0;                                        // > 0: points are sorted by cell
  double x0 = 0.0, y0 = 0.0;
  long nx = 0, ny = 0;
  std::vector<std::size_t> cell_start;                      // nx * ny + 1 offsets
};
using InputPtr = std::shared_ptr<const InputCloud>;

struct Job {
  std::string name;
  Eigen::Isometry3d pose;  // map_T_submap
  double time;
  std::vector<std::size_t> inputs;
};

void indexByCells(InputCloud& in, double cell) {
  const auto n = in.points.rows();
  if (n == 0) return;
  in.cell = cell;
  in.x0 = in.points.col(0).minCoeff();
  in.y0 = in.points.col(1).minCoeff();
  in.nx = static_cast<long>(std::floor((in.points.col(0).maxCoeff() - in.x0) / cell)) + 1;
  in.ny = static_cast<long>(std::floor((in.points.col(1).maxCoeff() - in.y0) / cell)) + 1;
  std::vector<std::size_t> cell_of(static_cast<std::size_t>(n));
  in.cell_start.assign(static_cast<std::size_t>(in.nx * in.ny + 1), 0);
  for (Eigen::Index i = 0; i < n; ++i) {
    const long cx = std::min(in.nx - 1, static_cast<long>((in.points(i, 0) - in.x0) / cell));
    const long cy = std::min(in.ny - 1, static_cast<long>((in.points(i, 1) - in.y0) / cell));
    cell_of[static_cast<std::size_t>(i)] = static_cast<std::size_t>(cy * in.nx + cx);
    ++in.cell_start[cell_of[static_cast<std::size_t>(i)] + 1];
  }
  for (std::size_t c = 1; c < in.cell_start.size(); ++c) in.cell_start[c] += in.cell_start[c - 1];
  std::vector<std::size_t> next(in.cell_start.begin(), in.cell_start.end() - 1);
  PointMatrix sorted(n, 3);
  for (Eigen::Index i = 0; i < n; ++i) sorted.row(static_cast<Eigen::Index>(next[cell_of[static_cast<std::size_t>(i)]]++)) = in.points.row(i);
  in.points.swap(sorted);
}

// The points of the inputs within `radius` (horizontally) of the submap origin, in the submap frame.
PointMatrix gather(const Job& job, const std::vector<InputPtr>& inputs, double radius) {
  std::vector<float> xyz;
  const double r2 = radius * radius;
  const Eigen::Isometry3d submap_inv = job.pose.inverse();
  for (const InputPtr& in : inputs) {
    const Eigen::Isometry3d t = submap_inv * in->pose;
    const auto take = [&](Eigen::Index begin, Eigen::Index end) {
      for (Eigen::Index i = begin; i < end; ++i) {
        const Eigen::Vector3d q = t * in->points.row(i).transpose().cast<double>();
        if (q.x() * q.x() + q.y() * q.y() <= r2)
          xyz.insert(xyz.end(), {static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z())});
      }
    };
    if (in->cell <= 0.0) {
      take(0, in->points.rows());
      continue;
    }
    // Tiles are axis-aligned with aerial submaps (both translate the map frame): the disc's box picks the cells.
    const Eigen::Vector3d c = in->pose.inverse() * job.pose.translation();
    const auto range = [&](double centre, double origin, long count, long* lo, long* hi) {
      *lo = std::max(0L, static_cast<long>(std::floor((centre - radius - origin) / in->cell)));
      *hi = std::min(count - 1, static_cast<long>(std::floor((centre + radius - origin) / in->cell)));
    };
    long x_lo, x_hi, y_lo, y_hi;
    range(c.x(), in->x0, in->nx, &x_lo, &x_hi);
    range(c.y(), in->y0, in->ny, &y_lo, &y_hi);
    for (long cy = y_lo; cy <= y_hi; ++cy)
      if (x_lo <= x_hi)
        take(static_cast<Eigen::Index>(in->cell_start[static_cast<std::size_t>(cy * in->nx + x_lo)]),
             static_cast<Eigen::Index>(in->cell_start[static_cast<std::size_t>(cy * in->nx + x_hi + 1)]));
  }
  return Eigen::Map<const PointMatrix>(xyz.data(), static_cast<Eigen::Index>(xyz.size() / 3), 3);
}

// A cloud a finished run wrote: a binary PCD whose data is complete and holds enough points. Outputs are written
// atomically, so this only rejects foreign or stale files.
bool validExisting(const std::string& path, std::size_t min_points) {
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  if (ec) return false;
  try {
    const io::PcdInfo info = io::readPcdInfo(path);
    return info.data_kind == "binary" && info.points >= min_points &&
           size == info.data_offset + static_cast<std::uint64_t>(info.points) * info.point_step;
  } catch (const Exception&) {
    return false;
  }
}

// Runs `jobs` in batches: loads the inputs a batch needs (each input once while it is still needed), processes
// the batch's submaps in parallel, frees the inputs no later submap needs.
SubmapReport runJobs(const std::vector<Job>& jobs, const std::function<InputPtr(std::size_t)>& load,
                     const SubmapGenerator::Options& config, const std::string& run,
                     const std::function<void(std::size_t, std::size_t)>& progress) {
  const auto start = std::chrono::steady_clock::now();
  const fs::path out(config.output_dir);
  std::error_code ec;
  fs::create_directories(out / "clouds", ec);
  if (ec) throw IOError("cannot create '" + (out / "clouds").string() + "': " + ec.message());
  const auto cloudPath = [&](const Job& j) { return (out / "clouds" / (j.name + ".pcd")).string(); };

  SubmapReport report;
  report.planned = jobs.size();
  std::vector<SubmapStatus> status(jobs.size(), SubmapStatus::kEmpty);
  std::vector<std::size_t> todo;
  for (std::size_t k = 0; k < jobs.size(); ++k) {
    if (config.resume && validExisting(cloudPath(jobs[k]), config.processing.min_points))
      status[k] = SubmapStatus::kExisting;
    else
      todo.push_back(k);
  }
  std::unordered_map<std::size_t, std::size_t> last_use;  // input -> last position in todo that needs it
  for (std::size_t p = 0; p < todo.size(); ++p)
    for (std::size_t i : jobs[todo[p]].inputs) last_use[i] = p;

  const int threads = pcl_hfl::getNumThreads();
  const std::size_t batch = config.batch > 0 ? config.batch : 4 * static_cast<std::size_t>(std::max(threads, 1));
  std::unordered_map<std::size_t, InputPtr> cache;
  std::size_t held = 0;
  std::exception_ptr error;
  std::mutex error_mutex;
  const auto capture = [&] {
    std::lock_guard<std::mutex> lock(error_mutex);
    if (!error) error = std::current_exception();
  };
  std::size_t done = jobs.size() - todo.size();
  for (std::size_t b = 0; b < todo.size(); b += batch) {
    const std::size_t e = std::min(todo.size(), b + batch);
    std::vector<std::size_t> needed;
    for (std::size_t p = b; p < e; ++p)
      for (std::size_t i : jobs[todo[p]].inputs)
        if (!cache.count(i)) needed.push_back(i);
    std::sort(needed.begin(), needed.end());
    needed.erase(std::unique(needed.begin(), needed.end()), needed.end());
    std::vector<InputPtr> loaded(needed.size());
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
    for (long k = 0; k < static_cast<long>(needed.size()); ++k) {
      try {
        loaded[static_cast<std::size_t>(k)] = load(needed[static_cast<std::size_t>(k)]);
      } catch (...) {
        capture();
      }
    }
    if (error) std::rethrow_exception(error);
    for (std::size_t k = 0; k < needed.size(); ++k) {
      held += static_cast<std::size_t>(loaded[k]->points.rows());
      cache.emplace(needed[k], std::move(loaded[k]));
    }
    report.inputs_loaded += needed.size();
    report.peak_points_held = std::max(report.peak_points_held, held);
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads)
    for (long p = static_cast<long>(b); p < static_cast<long>(e); ++p) {
      try {
        const Job& job = jobs[todo[static_cast<std::size_t>(p)]];
        std::vector<InputPtr> inputs;
        for (std::size_t i : job.inputs) inputs.push_back(cache.at(i));
        SubmapStatus s;
        const PointMatrix kept = processSubmap(gather(job, inputs, config.processing.radius), config.processing, &s);
        if (s == SubmapStatus::kWritten) io::writePointsPCD(cloudPath(job), kept);
        status[todo[static_cast<std::size_t>(p)]] = s;
      } catch (...) {
        capture();
      }
    }
    if (error) std::rethrow_exception(error);
    for (auto it = cache.begin(); it != cache.end();) {
      if (last_use[it->first] < e) {
        held -= static_cast<std::size_t>(it->second->points.rows());
        it = cache.erase(it);
      } else {
        ++it;
      }
    }
    done += e - b;
    if (progress) progress(done, jobs.size());
  }

  DatasetManifest listed;  // paths relative to the manifest
  for (std::size_t k = 0; k < jobs.size(); ++k) {
    switch (status[k]) {
      case SubmapStatus::kWritten: ++report.written; break;
      case SubmapStatus::kExisting: ++report.existing; break;
      case SubmapStatus::kEmpty: ++report.empty; continue;
      case SubmapStatus::kTooFewAfterGround: ++report.too_few_after_ground; continue;
      case SubmapStatus::kTooFewAfterVoxels: ++report.too_few_after_voxels; continue;
    }
    listed.entries.push_back(toManifestEntry({"clouds/" + jobs[k].name + ".pcd", jobs[k].pose, jobs[k].time}, run));
    report.manifest.entries.push_back(toManifestEntry({cloudPath(jobs[k]), jobs[k].pose, jobs[k].time}, run));
  }
  listed.writeCsv((out / "submaps.csv").string());
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

}  // namespace

PointMatrix processSubmap(const PointMatrix& local, const SubmapProcessing& p, SubmapStatus* status) {
  if (!(p.radius > 0.0)) throw InvalidInputError("the submap radius must be positive");
  if (p.voxel_size < 0.0) throw InvalidInputError("the voxel size must be >= 0");
  const double r2 = p.radius * p.radius;
  const auto finite = [](const PointMatrix& m, Eigen::Index i) {
    return std::isfinite(m(i, 0)) && std::isfinite(m(i, 1)) && std::isfinite(m(i, 2));
  };
  // The crop keeps a row whose z alone is not finite: it counts until a filter skips it (and goes at the end).
  std::vector<Eigen::Index> inside;
  for (Eigen::Index i = 0; i < local.rows(); ++i)
    if (static_cast<double>(local(i, 0)) * local(i, 0) + static_cast<double>(local(i, 1)) * local(i, 1) <= r2)
      inside.push_back(i);
  *status = SubmapStatus::kEmpty;
  if (inside.empty()) return PointMatrix();
  PointMatrix cloud;
  if (p.remove_ground) {
    std::vector<Eigen::Index> rows;
    std::vector<double> xyz;
    rows.reserve(inside.size());
    xyz.reserve(3 * inside.size());
    for (const Eigen::Index i : inside)
      if (finite(local, i)) {
        rows.push_back(i);
        xyz.insert(xyz.end(), {local(i, 0), local(i, 1), local(i, 2)});
      }
    std::vector<std::uint8_t> ground(rows.size(), 1);
    ClothSimulation csf(p.csf);
    csf.setNumberOfThreads(1);  // submaps run in parallel; CSF itself stays on one thread
    try {
      if (!rows.empty()) csf.classify(xyz.data(), rows.size(), ground.data());
    } catch (const InvalidInputError&) {
      // Parameters CSF refuses (or a cloth grid too large to index) leave no point, so the count drops the submap.
      ground.assign(ground.size(), 1);
    }
    cloud.resize(static_cast<Eigen::Index>(std::count(ground.begin(), ground.end(), 0)), 3);
    Eigen::Index k = 0;
    for (std::size_t j = 0; j < rows.size(); ++j)
      if (ground[j] == 0) cloud.row(k++) = local.row(rows[j]);
  } else {
    cloud.resize(static_cast<Eigen::Index>(inside.size()), 3);
    for (std::size_t j = 0; j < inside.size(); ++j) cloud.row(static_cast<Eigen::Index>(j)) = local.row(inside[j]);
  }
  *status = SubmapStatus::kTooFewAfterGround;
  if (static_cast<std::size_t>(cloud.rows()) < p.min_points) return PointMatrix();
  // A leaf too small for the extent, or points with no scale, leave no point: the count drops the submap.
  if (p.voxel_size > 0.0) {
    try {
      cloud = voxelDownsample(cloud, p.voxel_size);
    } catch (const InvalidInputError&) {
      cloud.resize(0, 3);
    }
  }
  if (p.pointnetvlad_normalize) {
    try {
      cloud = normalizePointNetVlad(cloud);
    } catch (const InvalidInputError&) {
      cloud.resize(0, 3);
    }
  }
  *status = SubmapStatus::kTooFewAfterVoxels;
  if (static_cast<std::size_t>(cloud.rows()) < p.min_points) return PointMatrix();
  *status = SubmapStatus::kWritten;
  Eigen::Index k = 0;  // without any filter, the rows whose z alone is not finite are still here
  for (Eigen::Index i = 0; i < cloud.rows(); ++i)
    if (finite(cloud, i)) cloud.row(k++) = cloud.row(i);
  cloud.conservativeResize(k, 3);
  return cloud;
}

SubmapReport SubmapGenerator::generateGround(const Sequence& seq, const GroundSampling& s) {
  const std::size_t n = seq.size();
  if (n == 0) throw InvalidInputError("sequence '" + seq.name + "' has no frame");
  const auto needTimes = [&](const char* why) {
    for (std::size_t i = 0; i < n; ++i)
      if (!std::isfinite(seq.frames[i].time) || (i > 0 && seq.frames[i].time < seq.frames[i - 1].time))
        throw InvalidInputError("sequence '" + seq.name + "' has frames without a time or out of time order, which " +
                                why + " needs");
  };
  std::vector<std::size_t> samples;
  if (s.every_frame) {
    for (std::size_t i = 0; i < n; ++i) samples.push_back(i);
  } else if (s.every_metres > 0.0) {
    double travelled = 0.0;
    samples.push_back(0);
    for (std::size_t i = 1; i < n; ++i) {
      travelled += (seq.frames[i].pose.translation() - seq.frames[i - 1].pose.translation()).norm();
      if (travelled >= s.every_metres) {
        samples.push_back(i);
        travelled = 0.0;
      }
    }
  } else if (s.rate_hz > 0.0) {
    needTimes("sampling by rate");
    const double period = 1.0 / s.rate_hz, t0 = seq.frames[0].time;
    double target = t0;
    for (std::size_t i = 0; i < n; ++i)
      if (seq.frames[i].time >= target) {
        samples.push_back(i);
        target = t0 + period * (std::floor((seq.frames[i].time - t0) / period) + 1.0);
      }
  } else {
    throw InvalidInputError("no ground sampling: give a rate, a distance or every frame");
  }
  if (s.window_frames < 0) needTimes("a time window");
  std::vector<Job> jobs;
  char name[32];
  for (std::size_t k = 0; k < samples.size(); ++k) {
    const std::size_t i = samples[k];
    Job job;
    std::snprintf(name, sizeof name, "%06zu", k);
    job.name = name;
    job.pose = seq.frames[i].pose;
    job.time = seq.frames[i].time;
    if (s.window_frames >= 0) {
      const std::size_t w = static_cast<std::size_t>(s.window_frames);
      for (std::size_t j = i > w ? i - w : 0; j <= std::min(n - 1, i + w); ++j) job.inputs.push_back(j);
    } else {
      const auto before = [](const SequenceFrame& f, double t) { return f.time < t; };
      const auto first = std::lower_bound(seq.frames.begin(), seq.frames.end(), job.time - 0.5 * s.window, before);
      for (auto f = first; f != seq.frames.end() && f->time <= job.time + 0.5 * s.window; ++f)
        job.inputs.push_back(static_cast<std::size_t>(f - seq.frames.begin()));
    }
    jobs.push_back(std::move(job));
  }
  const auto load = [&seq](std::size_t j) {
    auto in = std::make_shared<InputCloud>();
    io::LoadedCloud c = seq.loadFrame(j);
    in->points.swap(c.points);
    in->pose = seq.frames[j].pose * Eigen::Translation3d(c.origin);  // re-centred scans carry their offset
    return InputPtr(std::move(in));
  };
  return runJobs(jobs, load, config_, config_.run.empty() ? seq.name : config_.run, progress_);
}

SubmapReport SubmapGenerator::generateAerial(const TiledMap& map, const AerialGrid& grid) {
  if (!(grid.spacing > 0.0)) throw InvalidInputError("the aerial grid spacing must be positive");
  if (map.tiles.empty()) throw InvalidInputError("the map has no tile");
  const double r = config_.processing.radius, sp = grid.spacing;
  // Centres (row-major: y, then x) with the tiles their disc meets; only where there are tiles, however large
  // the regions are.
  std::map<std::pair<long long, long long>, std::vector<std::size_t>> centres;
  for (std::size_t t = 0; t < map.tiles.size(); ++t) {
    const MapTile& tile = map.tiles[t];
    for (long long iy = static_cast<long long>(std::ceil((tile.ymin - r) / sp)); iy * sp <= tile.ymax + r; ++iy)
      for (long long ix = static_cast<long long>(std::ceil((tile.xmin - r) / sp)); ix * sp <= tile.xmax + r; ++ix) {
        const double cx = ix * sp, cy = iy * sp;
        const double dx = std::max({tile.xmin - cx, 0.0, cx - tile.xmax});
        const double dy = std::max({tile.ymin - cy, 0.0, cy - tile.ymax});
        if (dx * dx + dy * dy <= r * r) centres[{iy, ix}].push_back(t);
      }
  }
  std::vector<Job> jobs;
  for (auto& c : centres) {
    const double cx = c.first.second * sp, cy = c.first.first * sp;
    if (!grid.regions.empty() &&
        std::none_of(grid.regions.begin(), grid.regions.end(), [&](const Region& g) { return g.contains(cx, cy); }))
      continue;
    Job job;
    job.name = "aerial_" + std::to_string(c.first.second) + "_" + std::to_string(c.first.first);
    job.pose = Eigen::Isometry3d(Eigen::Translation3d(cx, cy, 0.0));
    job.time = std::numeric_limits<double>::quiet_NaN();
    job.inputs = std::move(c.second);
    jobs.push_back(std::move(job));
  }
  if (jobs.empty()) throw InvalidInputError("no aerial grid centre lies inside the regions and near the map");
  const auto load = [&map](std::size_t t) {
    auto in = std::make_shared<InputCloud>();
    io::LoadedCloud c = io::loadPointsPCD(map.tiles[t].file);
    in->points.swap(c.points);
    in->pose = Eigen::Isometry3d(Eigen::Translation3d(map.tiles[t].origin + c.origin));
    indexByCells(*in, kTileCell);
    return InputPtr(std::move(in));
  };
  return runJobs(jobs, load, config_, config_.run.empty() ? "aerial" : config_.run, progress_);
}

}  // namespace datasets
}  // namespace pcl_hfl
