// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file cloth_simulation.h The Cloth Simulation Filter (CSF) ground classification on plain arrays, without PCL, so
 *  that the algorithm is compiled once and the PCL adapter (cloth_simulation_filter.h) stays a thin template.
 *  It reproduces the reference code (jianboqi/CSF, spec shared/spec/csf.md) label for label. */
#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

namespace pcl_hfl {

/** CSF parameters. The defaults are the reference's (`CSF::Params`); hotFormerLoc() gives the paper's settings. */
struct ClothSimulationOptions {
  double cloth_resolution = 1.0;  ///< grid spacing of the cloth in X and Y (m), > 0
  int rigidness = 3;              ///< index into the reference's spring tables (0..14; > 14 acts as fully rigid), >= 0
  double time_step = 0.65;        ///< dt of the Verlet step (only dt^2 is used), > 0
  double class_threshold = 0.5;   ///< ground if |Z_point - Z_cloth| < this (m), >= 0
  int iterations = 500;           ///< maximum number of time steps, >= 0
  bool slope_smoothing = true;    ///< the reference's post-processing of steep slopes (`bSloopSmooth`)

  /** HOTFormerLoc's ground removal (CS-Wild-Places pipeline): resolution 1.0, rigidness 2, threshold 0.5,
   *  slope smoothing on, dt 0.65, 500 iterations. */
  static ClothSimulationOptions hotFormerLoc();

  /** \throws InvalidInputError naming the first parameter outside the ranges above. */
  void validate() const;
};

/** What one run did (the quantities the fixtures record). */
struct ClothSimulationStats {
  int grid_width = 0;               ///< W: nodes along X
  int grid_height = 0;              ///< H: nodes along Y
  double origin[3] = {0, 0, 0};     ///< node (0, 0) in the reference's internal frame (X, -Z, Y)
  int nodes_with_point = 0;         ///< nodes that own a nearest point
  int nodes_filled_scanline = 0;    ///< empty nodes given a height from their row or column
  int nodes_filled_bfs = 0;         ///< empty nodes given a height by the neighbour search
  int iterations_run = 0;           ///< time steps simulated (the loop also ends once no particle can move)
  bool early_stop = false;          ///< stopped because the largest height change fell below 0.005
  std::vector<double> max_diff;     ///< largest height change of each time step
  int movable_before_slope = 0;     ///< movable particles when the simulation ended
  int movable_after_slope = 0;      ///< movable particles after the slope post-processing
  std::size_t num_ground = 0;       ///< points labelled ground
};

/** Optional per-node dumps in the layout of the fixtures' debug files (node k = j * W + i). Heights are world Z. */
struct ClothSimulationTrace {
  /** Input: the time steps (1-based) after which to store the cloth. */
  std::vector<int> snapshot_iterations;

  struct Snapshot {
    int iteration = 0;
    std::vector<double> cloth_z;
    std::vector<std::uint8_t> movable;
  };
  std::vector<Snapshot> snapshots;  ///< output, in the order the iterations were reached

  std::vector<double> terrain_z;                   ///< terrain height of each node
  std::vector<std::uint8_t> fill;                  ///< 0 own point, 1 scanline, 2 neighbour search
  std::vector<double> cloth_z_before_slope;        ///< cloth when the simulation ended
  std::vector<std::uint8_t> movable_before_slope;
  std::vector<double> cloth_z_final;               ///< cloth after the slope post-processing
  std::vector<std::uint8_t> movable_final;
};

/** Runs CSF on N points. Buffers are kept between runs, so one object per thread serves many clouds.
 *
 *  The serial reference relaxes the springs in one Gauss-Seidel sweep whose order decides the result. This
 *  implementation performs exactly the same floating-point operations on every particle in the same per-particle
 *  order, but interleaves rows in a wavefront so that independent dependency chains overlap in the CPU; the labels
 *  and cloth heights therefore equal the serial reference's at any thread count. Threads (OpenMP) are used only
 *  for the per-point classification, whose results are independent of the order.
 */
class ClothSimulation {
 public:
  explicit ClothSimulation(const ClothSimulationOptions& params = ClothSimulationOptions());
  ~ClothSimulation();
  /** Copies the parameters; the copy gets its own buffers. */
  ClothSimulation(const ClothSimulation& other);
  ClothSimulation& operator=(const ClothSimulation& other);
  ClothSimulation(ClothSimulation&&) noexcept;
  ClothSimulation& operator=(ClothSimulation&&) noexcept;

  void setOptions(const ClothSimulationOptions& params) { params_ = params; }
  const ClothSimulationOptions& getOptions() const { return params_; }

  /** Threads for the classification; 0 (default) = OpenMP's default (OMP_NUM_THREADS or the cores). */
  void setNumberOfThreads(unsigned int n) { num_threads_ = n; }
  unsigned int getNumberOfThreads() const { return num_threads_; }

  /** Classify points given as N rows of (X, Y, Z), Z up, row-major.
   *  \param labels N outputs: 1 = ground, 0 = off-ground, in input order.
   *  \param stats optional summary of the run; \param trace optional per-node dumps (costs memory and time).
   *  \throws InvalidInputError for N == 0, a non-finite coordinate, invalid parameters, or a cloth grid too large
   *          to index (coordinates in the wrong unit, or a resolution far too small). */
  void classify(const double* xyz, std::size_t n, std::uint8_t* labels, ClothSimulationStats* stats = nullptr,
                ClothSimulationTrace* trace = nullptr);

 private:
  struct Workspace;
  ClothSimulationOptions params_;
  unsigned int num_threads_ = 0;
  std::unique_ptr<Workspace> work_;
};

}  // namespace pcl_hfl
