// SPDX-License-Identifier: BSD-3-Clause
// bench_simulation: ray-casting throughput of the Embree scene (single rays, packets, streams; 1 and N threads), BVH
// build times, full lidar frames, and optionally the generation time of a preset world. Figures only, no checks.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <omp.h>

#include <pcl_hfl/simulation/embree_scene.h>
#include <pcl_hfl/simulation/lidar_simulator.h>
#include <pcl_hfl/simulation/platform_motion.h>
#include <pcl_hfl/simulation/random.h>
#include <pcl_hfl/simulation/scanner_model.h>
#include <pcl_hfl/simulation/traversal_planner.h>
#include <pcl_hfl/simulation/world_generator.h>
#include <pcl_hfl/simulation/world_simulation.h>

using namespace pcl_hfl::simulation;

namespace {
double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

void usage() {
  std::fprintf(stderr,
               "Usage: bench_simulation [--size M] [--threads N] [--rays N] [--repeats N] [--generate tiny|standard "
               "--out DIR]\n"
               "Builds a forest of M x M metres (default 1000), casts N rays (default 4,000,000) from handheld VLP-16 "
               "poses along its trails with every traversal mode on 1 and N threads (default 2), and times full "
               "lidar frames; --generate also times writing a preset world to DIR (removed afterwards).\n"
               "Example: bench_simulation --size 1000 --threads 2 --repeats 3\n");
}
}  // namespace

int main(int argc, char** argv) {
  double size = 1000.0;
  int threads = 2, repeats = 3;
  std::size_t n_rays = 4000000;
  std::string generate, out;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> const char* {
      if (i + 1 >= argc) {
        usage();
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--size") size = std::atof(next());
    else if (a == "--threads") threads = std::atoi(next());
    else if (a == "--rays") n_rays = static_cast<std::size_t>(std::atof(next()));
    else if (a == "--repeats") repeats = std::atoi(next());
    else if (a == "--generate") generate = next();
    else if (a == "--out") out = next();
    else {
      usage();
      return a == "-h" || a == "--help" ? 0 : 2;
    }
  }

  WorldOptions params;
  params.size_x = params.size_y = size;
  params.seed = 7;
  double t = now();
  const World::Ptr world = generateWorld(params);
  const double t_world = now() - t;
  const WorldState state = world->getState(0);
  std::size_t instanced = 0;
  for (const auto& inst : state.instances) instanced += world->getPrototypes()[inst.prototype].mesh.size();
  std::printf("forest %.0f x %.0f m: generated in %.2f s, %zu prototypes, %zu instances (%zu instanced triangles)\n",
              size, size, t_world, world->getPrototypes().size(), state.instances.size(), instanced);

  for (int th : {1, threads}) {
    EmbreeScene scene(world, th);
    t = now();
    scene.build(state, world->getBounds());
    const double t_build = now() - t;
    std::printf("BVH (%d build thread%s): prototypes %.3f s, scene %.3f s (terrain %zu triangles, %zu instances)\n", th,
                th == 1 ? "" : "s", scene.getStatistics().prototype_build_seconds, t_build,
                scene.getStatistics().unique_triangles, scene.getStatistics().instances);
  }
  EmbreeScene scene(world, threads);
  scene.build(state, world->getBounds());

  // Rays as a handheld VLP-16 fires them: poses along the trail loop, one revolution per pose.
  const auto runs = planRuns(*world, TraversalOptions());
  const Trajectory traj = followRoute(*world, runs.front().route, PlatformMotion::preset(Platform::kHandheld), 1);
  const ScannerModel vlp16 = ScannerModel::preset("vlp16");
  std::vector<Firing> firings;
  vlp16.pattern->generate(0, firings);
  std::vector<Ray> rays(n_rays);
  for (std::size_t i = 0; i < n_rays; ++i) {
    const std::size_t frame = i / firings.size();
    const Eigen::Isometry3d pose = traj.poseAt(std::fmod(frame * 0.37, traj.getEndTime()));
    rays[i].origin = pose.translation().cast<float>();
    rays[i].direction = (pose.linear().cast<float>() * firings[i % firings.size()].direction).normalized();
    rays[i].tfar = 100.0f;
  }
  std::vector<RayHit> hits(n_rays);
  const std::size_t chunk = 4096;
  std::printf("%zu VLP-16 rays (100 m), best of %d:\n", n_rays, repeats);
  for (auto mode : {TraversalMode::kSingle, TraversalMode::kPacket8, TraversalMode::kPacket16, TraversalMode::kStream})
    for (int th : {1, threads}) {
      double best = 1e30;
      for (int r = 0; r < repeats; ++r) {
        t = now();
#pragma omp parallel for schedule(dynamic, 1) num_threads(th)
        for (long c = 0; c < static_cast<long>((n_rays + chunk - 1) / chunk); ++c) {
          const std::size_t b = static_cast<std::size_t>(c) * chunk;
          scene.intersect(&rays[b], &hits[b], std::min(chunk, n_rays - b), mode);
        }
        best = std::min(best, now() - t);
      }
      std::size_t hit = 0;
      for (const auto& h : hits) hit += h.hit;
      std::printf("  %-8s %d thread%s: %6.2f M rays/s (%.1f %% hit)\n", toString(mode), th, th == 1 ? " " : "s",
                  n_rays / best / 1e6, 100.0 * hit / n_rays);
    }

  // Whole lidar frames (pulse generation, foliage walk, returns), as the simulator runs them.
  for (const char* name : {"vlp16", "vlp32c", "livox_avia"}) {
    LidarSimulator sim(scene, ScannerModel::preset(name), 1);
    sim.setThreads(threads);
    Scan scan;
    std::size_t pulses = 0, n = 0, points = 0;
    t = now();
    for (std::uint64_t f = 0; f < 40; ++f) {
      sim.scan(traj, f, 0.5 * f, scan);
      pulses += scan.pulses;
      n += scan.rays;
      points += scan.points.size();
    }
    const double dt = now() - t;
    std::printf("frames %-10s %d threads: %6.2f M pulses/s, %6.2f M rays/s, %.0f points/frame, %.1f ms/frame\n", name,
                threads, pulses / dt / 1e6, n / dt / 1e6, points / 40.0, dt / 40 * 1e3);
  }

  if (!generate.empty()) {
    if (out.empty()) {
      usage();
      return 2;
    }
    for (auto kind : {WorldKind::kForest, WorldKind::kUrban}) {
      SimulationOptions config = SimulationOptions::preset(generate, kind, 1);
      config.threads = threads;
      const std::string dir = out + "/bench_" + toString(kind);
      t = now();
      const SimulationSummary s = WorldSimulation(config).run(dir, true);
      std::printf("generate %s %s: %.1f s (world %.2f s, %zu scene builds %.2f s, rays %.2f M/s, realism %.1f s)\n",
                  generate.c_str(), toString(kind).c_str(), now() - t, s.world_seconds, s.scene_builds,
                  s.scene_build_seconds, s.raysPerSecond() / 1e6, s.realism_seconds);
      std::filesystem::remove_all(dir);
    }
  }
  return 0;
}
