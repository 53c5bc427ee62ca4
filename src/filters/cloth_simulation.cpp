// SPDX-License-Identifier: BSD-3-Clause
// Cloth Simulation Filter, written from shared/spec/csf.md (section numbers below refer to it). Every
// floating-point expression is evaluated as the reference evaluates it, in double, so cloth heights match the
// reference's bit for bit and the labels exactly.
#include <pcl_hfl/filters/cloth_simulation.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <type_traits>

#include <pcl_hfl/exceptions.h>

#ifdef _OPENMP
#include <omp.h>
#endif

namespace pcl_hfl {

namespace {

// Fixed constants of the reference (spec section 1).
constexpr double kGravity = 0.2;
constexpr double kDampingFactor = 1.0 - 0.01;
constexpr double kClothOffset = 0.05;
constexpr int kPadding = 2;
constexpr double kStopThreshold = 0.005;
constexpr double kSmoothThreshold = 0.3;
constexpr double kHeightThreshold = 9999;
constexpr int kMinComponent = 50;  // a component is post-processed if it has more particles than this
constexpr double kNoHeight = -9999999999.0;
constexpr double kFarDistance = 9999999999.0;
constexpr long long kMinParallelPoints = 20000;  // below this, threads cost more than the per-point work

// x / r, as the reference divides. When r is a power of two, x * (1 / r) is the same double (both are the exact
// quotient, rounded once), and a multiplication is several times cheaper than a division: the paper's 1.0 m cloth.
struct DivideBy {
  double r;
  double operator()(double x) const { return x / r; }
};
struct MultiplyBy {
  double inverse;
  double operator()(double x) const { return x * inverse; }
};
bool isPowerOfTwo(double r) {
  int exponent = 0;
  return std::frexp(r, &exponent) == 0.5;
}
/** Calls f(divide) with the cheapest functor that gives exactly x / r. */
template <typename F>
void withDivision(double r, F&& f) {
  if (isPowerOfTwo(r))
    f(MultiplyBy{1.0 / r});
  else
    f(DivideBy{r});
}

int threadCount(unsigned int requested) {
#ifdef _OPENMP
  return requested > 0 ? static_cast<int>(requested) : omp_get_max_threads();
#else
  (void)requested;
  return 1;
#endif
}

// Spring factors indexed by rigidness (section 7), the reference's literal decimals.
constexpr double kSingleMove[15] = {0,       0.3,     0.51,    0.657,   0.7599,  0.83193, 0.88235, 0.91765,
                                    0.94235, 0.95965, 0.97175, 0.98023, 0.98616, 0.99031, 0.99322};
constexpr double kDoubleMove[15] = {0,      0.3,    0.42,   0.468, 0.4872, 0.4949, 0.498, 0.4992,
                                    0.4997, 0.4999, 0.4999, 0.5,   0.5,    0.5,    0.5};

// Neighbour-list order of every particle (section 4): the Gauss-Seidel order of the sweep and the BFS order.
constexpr int kNumNeighbours = 16;
constexpr int kNeighbourDi[kNumNeighbours] = {-1, -1, -1, 0, 1, 1, 0, 1, -2, -2, -2, 0, 2, 2, 0, 2};
constexpr int kNeighbourDj[kNumNeighbours] = {-1, 0, 1, -1, -1, 0, 1, 1, -2, 0, 2, -2, -2, 0, 2, 2};

// Rows relaxed together in the wavefront, and the column lag between consecutive rows. A particle's spring block
// touches only particles within 2 columns and 2 rows, so blocks more than 4 columns apart are disjoint: with a lag
// of 5, every pair of blocks that share a particle still runs in the serial order (see timeStep).
constexpr int kLanes = 8;
constexpr int kLag = 5;
static_assert(kLanes % 2 == 0, "the kernels take lanes in pairs");

// Calls f(std::integral_constant<int, count>), for 0 < count <= L, so that kernels get a compile-time lane count.
template <int L, class F>
inline void withLanes(int count, F&& f) {
  if constexpr (L > 0) {
    if (count == L)
      f(std::integral_constant<int, L>());
    else
      withLanes<L - 1>(count, f);
  }
}

// {x, y} pairs in one SSE2 register (GCC/Clang vector extension; the x86-64 baseline has SSE2).
typedef double Pair __attribute__((vector_size(16)));

}  // namespace

ClothSimulationOptions ClothSimulationOptions::hotFormerLoc() {
  ClothSimulationOptions p;
  p.cloth_resolution = 1.0;
  p.rigidness = 2;
  p.class_threshold = 0.5;
  p.slope_smoothing = true;
  p.time_step = 0.65;
  p.iterations = 500;
  return p;
}

void ClothSimulationOptions::validate() const {
  if (!(std::isfinite(cloth_resolution) && cloth_resolution > 0))
    throw InvalidInputError("CSF: cloth_resolution must be finite and > 0, got " + std::to_string(cloth_resolution));
  if (rigidness < 0) throw InvalidInputError("CSF: rigidness must be >= 0, got " + std::to_string(rigidness));
  if (!(std::isfinite(time_step) && time_step > 0))
    throw InvalidInputError("CSF: time_step must be finite and > 0, got " + std::to_string(time_step));
  if (!(std::isfinite(class_threshold) && class_threshold >= 0))
    throw InvalidInputError("CSF: class_threshold must be finite and >= 0, got " + std::to_string(class_threshold));
  if (iterations < 0) throw InvalidInputError("CSF: iterations must be >= 0, got " + std::to_string(iterations));
}

/** All per-run state, structure of arrays. Terrain arrays use the node index k = j * W + i (x fastest). Particle
 *  arrays use a grid padded with 2 ghost nodes on each side, index pk = (j + 2) * Wp + i + 2: a ghost has the step
 *  factors 0, so its springs change nothing, and every particle's block runs the same unchecked code. */
struct ClothSimulation::Workspace {
  // Grid (section 3).
  int W = 0, H = 0, Wp = 0;
  double r = 1, ox = 0, oy = 0, oz = 0;
  std::vector<double> node_x, node_z;  // positions of columns and rows (they never change)
  int offset[kNumNeighbours] = {};     // padded index offsets of the 16 neighbours
  std::vector<int> row_start;          // wavefront step at which each row starts (sweep)

  // Terrain (section 5).
  std::vector<double> terrain;        // T: own nearest-point height, else the filled height
  std::vector<double> best_dist;      // squared distance of the nearest point so far
  std::vector<double> part_dist;      // per thread and node: the nearest point of the thread's block of points
  std::vector<long long> part_point;
  std::vector<std::uint8_t> has_point;
  std::vector<std::uint8_t> fill;     // 0 own, 1 scanline, 2 BFS
  std::vector<std::uint8_t> visited;  // shared by the BFS fill and the slope post-processing (section 5.3)
  std::vector<int> queue, popped;

  // Particles (sections 6-8), padded index.
  std::vector<double> y, y_old, height;  // height: T of the node, for the collision
  std::vector<std::uint8_t> movable;
  // Spring factors (see sweepMixed): movable ? D : S and movable ? 1 : 0, both 0 for a ghost.
  std::vector<double> step_factor, movable_factor;
  std::vector<std::uint8_t> movable_around;  // movable particles among a particle and its neighbours
  // The spare block: a ghost in the middle of 5 ghost rows past the grid's end (y 0, factors 0), so relaxing it
  // changes nothing; it fills the second lane of an odd lane count.
  int spare_block = 0;
  double D = 0, S = 0;
  int num_movable = 0;
  int integrated = 0, collided = 0;  // rows done in the current time step
  double max_diff = 0;

  // Slope post-processing (section 10), node index.
  std::vector<int> c_pos, comp, adj_start, adj, edges;
  std::vector<std::uint8_t> local_visited;

  // Input rows (X, Y, Z); the internal frame (section 2) is x = X, y = -Z, z = Y.
  const double* xyz = nullptr;

  int padded(int i, int j) const { return (j + 2) * Wp + i + 2; }
  int padded(int k) const { return padded(k % W, k / W); }

  void setupGrid(const double* points, std::size_t n, double resolution);
  void rasterise(std::size_t n, int threads);
  void fillTerrain(ClothSimulationStats& stats);
  double neighbourSearch(int p);
  void simulate(const ClothSimulationOptions& params, ClothSimulationStats& stats, ClothSimulationTrace* trace);
  void timeStep(double gravity_step);
  template <int L>
  void sweepMovable(const int* p);
  template <int L>
  void sweepMixed(const int* p);
  void integrateTo(int row, double gravity_step);
  void collideTo(int row);
  void freeze(int pk) {
    movable[pk] = 0;
    step_factor[pk] = S;
    movable_factor[pk] = 0.0;
    --num_movable;
  }
  void slopeSmoothing();
  void processComponent();
  void snapshot(std::vector<double>& z, std::vector<std::uint8_t>& mov) const;
};

ClothSimulation::ClothSimulation(const ClothSimulationOptions& params)
    : params_(params), work_(std::make_unique<Workspace>()) {}
ClothSimulation::~ClothSimulation() = default;
ClothSimulation::ClothSimulation(const ClothSimulation& other)
    : params_(other.params_), num_threads_(other.num_threads_), work_(std::make_unique<Workspace>()) {}
ClothSimulation& ClothSimulation::operator=(const ClothSimulation& other) {
  params_ = other.params_;
  num_threads_ = other.num_threads_;
  return *this;
}
ClothSimulation::ClothSimulation(ClothSimulation&&) noexcept = default;
ClothSimulation& ClothSimulation::operator=(ClothSimulation&&) noexcept = default;

// Section 2 (axis inversion) and section 3 (bounding box over all points, origin, size, node positions).
void ClothSimulation::Workspace::setupGrid(const double* points, std::size_t n, double resolution) {
  xyz = points;
  double lo[3] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                  std::numeric_limits<double>::infinity()};
  double hi[3] = {-lo[0], -lo[1], -lo[2]};
  for (std::size_t k = 0; k < n; ++k) {
    const double x = xyz[3 * k], y_ = -xyz[3 * k + 2], z = xyz[3 * k + 1];
    if (!(std::isfinite(x) && std::isfinite(y_) && std::isfinite(z)))
      throw InvalidInputError("CSF: point " + std::to_string(k) + " has a non-finite coordinate");
    lo[0] = std::min(lo[0], x), hi[0] = std::max(hi[0], x);
    lo[1] = std::min(lo[1], y_), hi[1] = std::max(hi[1], y_);
    lo[2] = std::min(lo[2], z), hi[2] = std::max(hi[2], z);
  }
  r = resolution;
  ox = lo[0] - kPadding * r;
  oy = hi[1] + kClothOffset;
  oz = lo[2] - kPadding * r;
  const double cells_x = std::floor((hi[0] - lo[0]) / r), cells_z = std::floor((hi[2] - lo[2]) / r);
  // Particles are indexed with int; refuse grids beyond that (a cloud in millimetres, a tiny resolution).
  const double limit = std::numeric_limits<int>::max() / 2;
  if (!(cells_x + 2 * kPadding <= limit && cells_z + 2 * kPadding <= limit &&
        (cells_x + 2 * kPadding) * (cells_z + 2 * kPadding) <= limit))
    throw InvalidInputError("CSF: a cloth of " + std::to_string(cells_x + 2 * kPadding) + " x " +
                            std::to_string(cells_z + 2 * kPadding) +
                            " nodes is too large (check the coordinate unit and the cloth resolution)");
  W = static_cast<int>(cells_x) + 2 * kPadding;
  H = static_cast<int>(cells_z) + 2 * kPadding;
  node_x.resize(W);
  node_z.resize(H);
  for (int i = 0; i < W; ++i) node_x[i] = ox + i * r;
  for (int j = 0; j < H; ++j) node_z[j] = oz + j * r;
  Wp = W + 4;
  for (int n_ = 0; n_ < kNumNeighbours; ++n_) offset[n_] = kNeighbourDj[n_] * Wp + kNeighbourDi[n_];
  // Row r starts kLag steps after row r - 1, and not before row r - kLanes has finished (at most kLanes rows are
  // in flight).
  row_start.resize(H);
  for (int j = 0; j < H; ++j)
    row_start[j] = std::max(j > 0 ? row_start[j - 1] + kLag : 0, j >= kLanes ? row_start[j - kLanes] + W : 0);
}

// Section 5.1: each node takes the height of the horizontally nearest point among those rounding to it (the first
// on a tie). Each thread keeps the nearest point of every node over its own contiguous block of points; the blocks are
// merged in point order with the same strict '<', so the first of the nearest points wins, as in the serial loop. (For
// a submap of 300k points on a 3,600-node cloth, this loop and the classification are half of the time.)
void ClothSimulation::Workspace::rasterise(std::size_t n, int threads) {
  const std::size_t nodes = static_cast<std::size_t>(W) * H;
  terrain.assign(nodes, kNoHeight);
  best_dist.assign(nodes, kFarDistance);
  has_point.assign(nodes, 0);
  const long long count = static_cast<long long>(n);
  if (count < kMinParallelPoints) threads = 1;
  part_dist.assign(static_cast<std::size_t>(threads) * nodes, kFarDistance);
  part_point.assign(static_cast<std::size_t>(threads) * nodes, -1);
  withDivision(r, [&](auto divide) {
#ifdef _OPENMP
#pragma omp parallel num_threads(threads)
#endif
    {
#ifdef _OPENMP
      const int t = omp_get_thread_num(), team = omp_get_num_threads();
#else
      const int t = 0, team = 1;
#endif
      double* dist = part_dist.data() + static_cast<std::size_t>(t) * nodes;
      long long* point = part_point.data() + static_cast<std::size_t>(t) * nodes;
      for (long long k = count * t / team, end = count * (t + 1) / team; k < end; ++k) {
        const double x = xyz[3 * k], z = xyz[3 * k + 1];
        const double dx = x - ox, dz = z - oz;
        // Round to the nearest node; by construction 0 <= col < W, the clamp only guards memory.
        const int col = std::min(static_cast<int>(divide(dx) + 0.5), W - 1);
        const int row = std::min(static_cast<int>(divide(dz) + 0.5), H - 1);
        const int node = row * W + col;
        const double ex = x - node_x[col], ez = z - node_z[row];
        const double d = ex * ex + ez * ez;
        if (d < dist[node]) {
          dist[node] = d;
          point[node] = k;
        }
      }
#ifdef _OPENMP
#pragma omp barrier
#pragma omp for schedule(static)
#endif
      for (long long node = 0; node < static_cast<long long>(nodes); ++node)
        for (int b = 0; b < team; ++b) {
          const std::size_t at = static_cast<std::size_t>(b) * nodes + node;
          if (part_dist[at] < best_dist[node]) {
            best_dist[node] = part_dist[at];
            terrain[node] = -xyz[3 * part_point[at] + 2];
            has_point[node] = 1;
          }
        }
    }
  });
}

// Sections 5.2 and 5.3. A row that owns any point gives each empty node the nearest owned node to its right, else
// to its left; a row without points searches its column downwards (j - 1 ... 0), then upwards; the rest use the
// neighbour BFS, in node order, because of its visited flags.
void ClothSimulation::Workspace::fillTerrain(ClothSimulationStats& stats) {
  const std::size_t nodes = static_cast<std::size_t>(W) * H;
  fill.assign(nodes, 0);
  visited.assign(nodes, 0);
  std::vector<std::uint8_t> row_empty(H, 1);
  for (int j = 0; j < H; ++j) {
    const int base = j * W;
    int next = -1;  // nearest owned node to the right
    for (int i = W - 1; i >= 0; --i) {
      if (has_point[base + i]) {
        next = base + i;
        row_empty[j] = 0;
      } else if (next >= 0) {
        terrain[base + i] = terrain[next];
        fill[base + i] = 1;
      }
    }
    if (row_empty[j]) continue;
    int last = -1;  // nearest owned node to the left, for the nodes right of the row's last point
    for (int i = 0; i < W; ++i) {
      if (has_point[base + i])
        last = base + i;
      else if (fill[base + i] == 0 && last >= 0) {
        terrain[base + i] = terrain[last];
        fill[base + i] = 1;
      }
    }
  }
  // Empty rows: upwards first (it is the lower priority, overwritten by a hit downwards).
  std::vector<int> column_owner(W, -1);
  for (int j = H - 1; j >= 0; --j) {
    for (int i = 0; i < W; ++i) {
      const int k = j * W + i;
      if (has_point[k])
        column_owner[i] = k;
      else if (row_empty[j] && column_owner[i] >= 0) {
        terrain[k] = terrain[column_owner[i]];
        fill[k] = 1;
      }
    }
  }
  std::fill(column_owner.begin(), column_owner.end(), -1);
  for (int j = 0; j < H; ++j) {
    for (int i = 0; i < W; ++i) {
      const int k = j * W + i;
      if (has_point[k])
        column_owner[i] = k;
      else if (row_empty[j] && column_owner[i] >= 0) {
        terrain[k] = terrain[column_owner[i]];
        fill[k] = 1;
      }
    }
  }
  stats.nodes_with_point = stats.nodes_filled_scanline = stats.nodes_filled_bfs = 0;
  for (std::size_t k = 0; k < nodes; ++k) {
    if (has_point[k])
      ++stats.nodes_with_point;
    else if (fill[k] == 1)
      ++stats.nodes_filled_scanline;
    else {
      terrain[k] = neighbourSearch(static_cast<int>(k));
      fill[k] = 2;
      ++stats.nodes_filled_bfs;
    }
  }
}

// Section 5.3, literally: the start's neighbours are queued without marking them, the start stays marked, and on
// success every popped or still queued node is unmarked.
double ClothSimulation::Workspace::neighbourSearch(int p) {
  queue.clear();
  popped.clear();
  const int pi = p % W, pj = p / W;
  for (int n_ = 0; n_ < kNumNeighbours; ++n_) {
    const int i = pi + kNeighbourDi[n_], j = pj + kNeighbourDj[n_];
    if (i < 0 || i >= W || j < 0 || j >= H) continue;
    visited[p] = 1;
    queue.push_back(j * W + i);
  }
  for (std::size_t head = 0; head < queue.size(); ++head) {
    const int u = queue[head];
    popped.push_back(u);
    if (has_point[u]) {
      for (const int v : popped) visited[v] = 0;
      for (std::size_t t = head + 1; t < queue.size(); ++t) visited[queue[t]] = 0;
      return terrain[u];
    }
    const int ui = u % W, uj = u / W;
    for (int n_ = 0; n_ < kNumNeighbours; ++n_) {
      const int i = ui + kNeighbourDi[n_], j = uj + kNeighbourDj[n_];
      if (i < 0 || i >= W || j < 0 || j >= H) continue;
      const int v = j * W + i;
      if (!visited[v]) {
        visited[v] = 1;
        queue.push_back(v);
      }
    }
  }
  return kNoHeight;
}

// Spring blocks (section 7) of 2 * L particles whose particle sets are disjoint, interleaved operation by operation
// so that their dependency chains overlap, two blocks per SSE2 register (packed IEEE operations give each lane the
// result of the scalar operation); each block's own operations keep their order. p[2l], p[2l + 1] are the
// particles of lane pair l. Here every particle of the blocks is movable, so every step factor is D (section 7,
// first case).
template <int L>
void ClothSimulation::Workspace::sweepMovable(const int* p) {
  double* const yv = y.data();
  Pair yp[L];
#pragma GCC unroll 8
  for (int l = 0; l < L; ++l) yp[l] = Pair{yv[p[2 * l]], yv[p[2 * l + 1]]};
  const Pair d = {D, D};
#pragma GCC unroll 16
  for (int n_ = 0; n_ < kNumNeighbours; ++n_) {
    const int off = offset[n_];
#pragma GCC unroll 8
    for (int l = 0; l < L; ++l) {
      const int qa = p[2 * l] + off, qb = p[2 * l + 1] + off;
      Pair yq = {yv[qa], yv[qb]};
      const Pair cd = (yq - yp[l]) * d;
      yp[l] = yp[l] + cd;
      yq = yq - cd;
      yv[qa] = yq[0];
      yv[qb] = yq[1];
    }
  }
#pragma GCC unroll 8
  for (int l = 0; l < L; ++l) {
    yv[p[2 * l]] = yp[l][0];
    yv[p[2 * l + 1]] = yp[l][1];
  }
}

// As sweepMovable, for any blocks: the factors come from the movable flags (and are 0 towards ghosts). For a
// spring (p, q) the step factor of p is step_factor[q] * movable_factor[p] and that of q is
// movable_factor[q] * step_factor[p]: exact products equal to the reference's case analysis.
template <int L>
void ClothSimulation::Workspace::sweepMixed(const int* p) {
  double* const yv = y.data();
  const double* const sf = step_factor.data();
  const double* const mf = movable_factor.data();
  Pair yp[L], own_mov[L], own_step[L];
#pragma GCC unroll 8
  for (int l = 0; l < L; ++l) {
    const int a = p[2 * l], b = p[2 * l + 1];
    yp[l] = Pair{yv[a], yv[b]};
    own_mov[l] = Pair{mf[a], mf[b]};
    own_step[l] = Pair{sf[a], sf[b]};
  }
#pragma GCC unroll 16
  for (int n_ = 0; n_ < kNumNeighbours; ++n_) {
    const int off = offset[n_];
#pragma GCC unroll 8
    for (int l = 0; l < L; ++l) {
      const int qa = p[2 * l] + off, qb = p[2 * l + 1] + off;
      const Pair for_p = Pair{sf[qa], sf[qb]} * own_mov[l];
      const Pair for_q = Pair{mf[qa], mf[qb]} * own_step[l];
      Pair yq = {yv[qa], yv[qb]};
      const Pair c = yq - yp[l];
      yp[l] = yp[l] + c * for_p;
      yq = yq - c * for_q;
      yv[qa] = yq[0];
      yv[qb] = yq[1];
    }
  }
#pragma GCC unroll 8
  for (int l = 0; l < L; ++l) {
    yv[p[2 * l]] = yp[l][0];
    yv[p[2 * l + 1]] = yp[l][1];
  }
}

// Section 6: Verlet step of the movable particles of the rows not yet integrated, up to row (exclusive).
void ClothSimulation::Workspace::integrateTo(int row, double gravity_step) {
  row = std::min(row, H);
  for (; integrated < row; ++integrated) {
    double* yr = y.data() + padded(0, integrated);
    double* old = y_old.data() + padded(0, integrated);
    const std::uint8_t* mov = movable.data() + padded(0, integrated);
    for (int i = 0; i < W; ++i) {  // branch-free: the frozen pattern is irregular
      const double cur = yr[i];
      const double next = (cur + (cur - old[i]) * kDampingFactor) + gravity_step;
      yr[i] = mov[i] ? next : cur;
      old[i] = mov[i] ? cur : old[i];
    }
  }
}

// Sections 9.3 and 8 for the rows not yet collided, up to row (exclusive): the largest change of the movable
// particles, then the collision.
void ClothSimulation::Workspace::collideTo(int row) {
  row = std::min(row, H);
  for (; collided < row; ++collided) {
    for (int pk = padded(0, collided), end = pk + W; pk < end; ++pk) {
      if (!movable[pk]) continue;
      max_diff = std::max(max_diff, std::fabs(y_old[pk] - y[pk]));
      if (y[pk] < height[pk]) {
        y[pk] = y[pk] + (height[pk] - y[pk]);
        freeze(pk);
        for (const int off : offset) --movable_around[pk + off];
        --movable_around[pk];
      }
    }
  }
}

// One time step (section 9, steps 1-4) as one wavefront over the rows. Block (i, j) runs at step
// row_start[j] + i. Two blocks that share a particle are at most 4 columns and 4 rows apart; for rows a < b,
// row_start[b] - row_start[a] >= kLag (b - a) >= 5, so such a block of row a runs strictly before the one of row b,
// as in the serial row-major order; blocks of one step are >= kLag columns apart, hence disjoint, and may run in
// any order or interleaved. Same-row blocks keep their order. A block whose particles are all unmovable changes
// nothing and is skipped. The Verlet step of a row is done just before the first block that touches it (the start
// of the row 2 below) and the measure + collision of a row once every block touching it is done (the end of the row
// 2 above): each particle sees the same operations in the same order as with three full passes, while the rows in
// flight stay in cache. The collision changes flags only of rows no block in flight touches.
void ClothSimulation::Workspace::timeStep(double gravity_step) {
  integrated = collided = 0;
  max_diff = 0;
  int first = 0, last = 0;  // rows in flight: [first, last)
  int blocks[kLanes];
  for (int t = 0; first < H; ++t) {
    for (; last < H && row_start[last] <= t; ++last) integrateTo(last + 3, gravity_step);
    for (; first < last && row_start[first] + W <= t; ++first) collideTo(first - 1);
    // One kernel per step: two would run one after the other, each waiting on its own dependency chains.
    int count = 0;
    bool all_movable = true;
    for (int j = first; j < last; ++j) {
      const int pk = padded(t - row_start[j], j);
      const int around = movable_around[pk];
      blocks[count] = pk;
      count += around > 0;
      all_movable &= around == kNumNeighbours + 1;
    }
    if (count & 1) blocks[count++] = spare_block;  // lanes go in pairs
    if (all_movable)
      withLanes<kLanes / 2>(count / 2, [&](auto pairs) { sweepMovable<decltype(pairs)::value>(blocks); });
    else
      withLanes<kLanes / 2>(count / 2, [&](auto pairs) { sweepMixed<decltype(pairs)::value>(blocks); });
  }
  collideTo(H);
}

void ClothSimulation::Workspace::snapshot(std::vector<double>& z, std::vector<std::uint8_t>& mov) const {
  z.resize(static_cast<std::size_t>(W) * H);
  mov.resize(z.size());
  for (int j = 0, k = 0; j < H; ++j)
    for (int i = 0; i < W; ++i, ++k) {
      z[k] = -y[padded(i, j)];
      mov[k] = movable[padded(i, j)];
    }
}

void ClothSimulation::Workspace::simulate(const ClothSimulationOptions& params, ClothSimulationStats& stats,
                                          ClothSimulationTrace* trace) {
  const std::size_t padded_nodes = static_cast<std::size_t>(Wp) * (H + 4 + 5);
  const int rig = params.rigidness;
  D = rig > 14 ? 0.5 : kDoubleMove[rig];
  S = rig > 14 ? 1.0 : kSingleMove[rig];
  y.assign(padded_nodes, 0.0);
  y_old.assign(padded_nodes, 0.0);
  height.assign(padded_nodes, 0.0);
  movable.assign(padded_nodes, 0);
  step_factor.assign(padded_nodes, 0.0);
  movable_factor.assign(padded_nodes, 0.0);
  // Ghosts never reach 0, so they never count as dead blocks, and are never read anyway.
  movable_around.assign(padded_nodes, kNumNeighbours + 1);
  for (int j = 0, k = 0; j < H; ++j)
    for (int i = 0; i < W; ++i, ++k) {
      const int pk = padded(i, j);
      y[pk] = y_old[pk] = oy;
      height[pk] = terrain[k];
      movable[pk] = 1;
      step_factor[pk] = D;
      movable_factor[pk] = 1.0;
      int around = 1;
      for (int n_ = 0; n_ < kNumNeighbours; ++n_) {
        const int qi = i + kNeighbourDi[n_], qj = j + kNeighbourDj[n_];
        around += qi >= 0 && qi < W && qj >= 0 && qj < H;
      }
      movable_around[pk] = static_cast<std::uint8_t>(around);
    }
  spare_block = padded(0, H + 4);
  num_movable = W * H;
  const double dt2 = params.time_step * params.time_step;
  const double acceleration = 0.0 + (-kGravity * dt2) / 1.0;  // the force is added once, mass 1 (section 6)
  const double gravity_step = acceleration * dt2;
  // Once no particle can move a step changes nothing, so the loop ends there (the reference runs on idle).
  for (int it = 1; it <= params.iterations && num_movable > 0; ++it) {
    timeStep(gravity_step);
    stats.max_diff.push_back(max_diff);
    stats.iterations_run = it;
    if (trace) {
      const auto& want = trace->snapshot_iterations;
      if (std::find(want.begin(), want.end(), it) != want.end()) {
        trace->snapshots.emplace_back();
        trace->snapshots.back().iteration = it;
        snapshot(trace->snapshots.back().cloth_z, trace->snapshots.back().movable);
      }
    }
    if (max_diff != 0 && max_diff < kStopThreshold) {
      stats.early_stop = true;
      break;
    }
  }
}

// Section 10.1: 4-connected components of movable particles, seeds scanned column-major.
void ClothSimulation::Workspace::slopeSmoothing() {
  c_pos.assign(static_cast<std::size_t>(W) * H, 0);
  for (int i = 0; i < W; ++i) {
    for (int j = 0; j < H; ++j) {
      const int seed = j * W + i;
      if (!movable[padded(i, j)] || visited[seed]) continue;
      comp.assign(1, seed);
      visited[seed] = 1;
      adj_start.assign(1, 0);
      adj.clear();
      // comp doubles as the FIFO queue: particles are dequeued in the order they were added.
      for (std::size_t head = 0; head < comp.size(); ++head) {
        const int u = comp[head];
        const int ui = u % W, uj = u / W;
        const int cand[4] = {ui > 0 ? u - 1 : -1, ui < W - 1 ? u + 1 : -1, uj > 0 ? u - W : -1,
                             uj < H - 1 ? u + W : -1};
        for (const int v : cand) {
          if (v < 0 || !movable[padded(v)]) continue;
          if (!visited[v]) {
            visited[v] = 1;
            c_pos[v] = static_cast<int>(comp.size());
            adj.push_back(c_pos[v]);
            comp.push_back(v);
          } else {
            adj.push_back(c_pos[v]);
          }
        }
        adj_start.push_back(static_cast<int>(adj.size()));
      }
      if (comp.size() > static_cast<std::size_t>(kMinComponent)) processComponent();
    }
  }
}

// Sections 10.2 (edge particles, cascading in component order) and 10.3 (propagation along smooth terrain).
void ClothSimulation::Workspace::processComponent() {
  edges.clear();
  for (std::size_t m = 0; m < comp.size(); ++m) {
    const int u = comp[m];
    const int ui = u % W, uj = u / W;
    const int cand[4] = {ui > 0 ? u - 1 : -1, ui < W - 1 ? u + 1 : -1, uj > 0 ? u - W : -1, uj < H - 1 ? u + W : -1};
    for (const int v : cand) {
      if (v < 0 || movable[padded(v)]) continue;
      double& yu = y[padded(u)];
      if (std::fabs(terrain[u] - terrain[v]) < kSmoothThreshold && (yu - terrain[u]) < kHeightThreshold) {
        yu = yu + (terrain[u] - yu);
        freeze(padded(u));
        edges.push_back(static_cast<int>(m));
        break;
      }
    }
  }
  local_visited.assign(comp.size(), 0);
  for (const int m : edges) local_visited[m] = 1;
  // edges doubles as the FIFO queue.
  for (std::size_t head = 0; head < edges.size(); ++head) {
    const int m = edges[head];
    const int u = comp[m];
    for (int a = adj_start[m]; a < adj_start[m + 1]; ++a) {
      const int nl = adj[a];
      const int v = comp[nl];
      const int pv = padded(v);
      if (std::fabs(terrain[u] - terrain[v]) < kSmoothThreshold && std::fabs(y[pv] - terrain[v]) < kHeightThreshold) {
        if (movable[pv]) {
          y[pv] = y[pv] + (terrain[v] - y[pv]);
          freeze(pv);
        }
        if (!local_visited[nl]) {
          local_visited[nl] = 1;
          edges.push_back(nl);
        }
      }
    }
  }
}

void ClothSimulation::classify(const double* xyz, std::size_t n, std::uint8_t* labels, ClothSimulationStats* stats,
                               ClothSimulationTrace* trace) {
  params_.validate();
  if (n == 0) throw InvalidInputError("CSF: empty point cloud");
  ClothSimulationStats local;
  ClothSimulationStats& st = stats ? *stats : local;
  st = ClothSimulationStats();
  if (trace) trace->snapshots.clear();
  Workspace& w = *work_;
  w.setupGrid(xyz, n, params_.cloth_resolution);
  st.grid_width = w.W;
  st.grid_height = w.H;
  st.origin[0] = w.ox;
  st.origin[1] = w.oy;
  st.origin[2] = w.oz;
  const int threads = threadCount(num_threads_);
  w.rasterise(n, threads);
  w.fillTerrain(st);
  w.simulate(params_, st, trace);
  st.movable_before_slope = w.num_movable;
  if (trace) {
    trace->terrain_z.resize(w.terrain.size());
    for (std::size_t k = 0; k < w.terrain.size(); ++k) trace->terrain_z[k] = -w.terrain[k];
    trace->fill = w.fill;
    w.snapshot(trace->cloth_z_before_slope, trace->movable_before_slope);
  }
  if (params_.slope_smoothing) w.slopeSmoothing();
  st.movable_after_slope = w.num_movable;
  if (trace) w.snapshot(trace->cloth_z_final, trace->movable_final);

  // Section 11: bilinear cloth height over the cell containing the point; independent per point.
  const double r = w.r, ox = w.ox, oz = w.oz, threshold = params_.class_threshold;
  const int W = w.W, H = w.H, Wp = w.Wp;
  const double* cy = w.y.data();
  const long long count = static_cast<long long>(n);
  std::size_t ground = 0;
  withDivision(r, [&](auto divide) {
#ifdef _OPENMP
#pragma omp parallel for num_threads(threads) reduction(+ : ground) schedule(static) if (count >= kMinParallelPoints)
#endif
    for (long long k = 0; k < count; ++k) {
      const double dx = xyz[3 * k] - ox, dz = xyz[3 * k + 1] - oz;
      // Truncate to the cell; by construction c0 + 1 < W and r0 + 1 < H, the clamp only guards memory.
      const int c0 = std::min(static_cast<int>(divide(dx)), W - 2), r0 = std::min(static_cast<int>(divide(dz)), H - 2);
      const double fx = divide(dx - c0 * r), fz = divide(dz - r0 * r);
      const int k00 = (r0 + 2) * Wp + c0 + 2;
      const double cloth = cy[k00] * (1 - fx) * (1 - fz) + cy[k00 + Wp] * (1 - fx) * fz + cy[k00 + Wp + 1] * fx * fz +
                           cy[k00 + 1] * fx * (1 - fz);
      const bool is_ground = std::fabs(cloth - -xyz[3 * k + 2]) < threshold;
      labels[k] = is_ground ? 1 : 0;
      ground += is_ground;
    }
  });
  st.num_ground = ground;
}

}  // namespace pcl_hfl
