// SPDX-License-Identifier: BSD-3-Clause
// Index (DescriptorIndex), PlaceRecognizer, and the geometric verification (MatchVerifier) with its relative pose.
#include <limits>
#include <optional>

#include <pcl_hfl/place_recognizer.h>
#include <pcl_hfl/retrieval/descriptor_index.h>
#include <pcl_hfl/retrieval/positions.h>
#include <pcl_hfl/verification/match_verifier.h>

#include "bindings.h"
#include "model_source.h"

namespace pcl_hfl_python {

namespace {

using pcl_hfl::InvalidInputError;
using pcl_hfl::retrieval::DescriptorIndex;
using pcl_hfl::retrieval::IndexParams;
using pcl_hfl::retrieval::Position;

// ---- positions: (x, y) / (x, y, z) sequences or 4 x 4 poses world_T_entry in; tuples and 4 x 4 arrays out ----

Eigen::Matrix4d matrix4Arg(const py::handle& object, const char* what) {
  const auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(object);
  if (!a || a.ndim() != 2 || a.shape(0) != 4 || a.shape(1) != 4)
    throw InvalidInputError(std::string(what) + " must be a 4 x 4 matrix");
  Eigen::Matrix4d m;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m(r, c) = a.at(r, c);
  return m;
}

/** A rigid transform: a rotation block within 1e-4 of orthonormal (poses read from text files carry ~6 digits)
 *  with determinant 1, bottom row 0 0 0 1; stored as its unit quaternion. */
Eigen::Isometry3d isometryArg(const py::handle& object, const char* what) {
  const Eigen::Matrix4d m = matrix4Arg(object, what);
  const Eigen::Matrix3d r = m.topLeftCorner<3, 3>();
  if (!m.allFinite() || (r * r.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-4 ||
      r.determinant() < 0 || (m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 0)
    throw InvalidInputError(std::string(what) + " must be a rigid transform (rotation, translation, last row 0 0 0 1)");
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = r;
  t.translation() = m.topRightCorner<3, 1>();
  return t;
}

Position positionArg(const py::handle& object) {
  if (py::isinstance<py::array>(object) && py::reinterpret_borrow<py::array>(object).ndim() == 2)
    return pcl_hfl::retrieval::validatedPosition(pcl_hfl::retrieval::positionFromPose(isometryArg(object, "a pose")));
  const auto values = object.cast<std::vector<double>>();
  if (values.size() != 2 && values.size() != 3)
    throw InvalidInputError("a position is (x, y), (x, y, z) or a 4 x 4 pose, not " + std::to_string(values.size()) +
                            " numbers");
  Position p;
  p.x = values[0];
  p.y = values[1];
  p.has_z = values.size() == 3;
  if (p.has_z) p.z = values[2];
  return pcl_hfl::retrieval::validatedPosition(p);
}

std::optional<Position> optionalPositionArg(const py::object& object) {
  if (object.is_none()) return std::nullopt;
  return positionArg(object);
}

py::object positionObject(const std::optional<Position>& p) {
  if (!p) return py::none();
  if (p->has_z) return py::make_tuple(p->x, p->y, p->z);
  return py::make_tuple(p->x, p->y);
}

py::object poseObject(const std::optional<Eigen::Isometry3d>& pose) {
  if (!pose) return py::none();
  return toArray(Eigen::MatrixXd(pose->matrix()));
}

/** world_T_entry of a position with an orientation, else None. */
py::object poseObject(const std::optional<Position>& p) {
  if (!p || !p->has_orientation) return py::none();
  return poseObject(std::optional<Eigen::Isometry3d>(pcl_hfl::retrieval::toIsometry(*p)));
}

std::vector<pcl_hfl::retrieval::PositionRecord> positionRecordsArg(const py::handle& records) {
  if (py::isinstance<py::str>(records) || py::hasattr(records, "__fspath__"))
    return pcl_hfl::retrieval::readPositionsCsv(pathArg(records));
  // A mapping name -> (x, y[, z]).
  std::vector<pcl_hfl::retrieval::PositionRecord> out;
  for (const auto& item : records.cast<py::dict>()) {
    pcl_hfl::retrieval::PositionRecord r;
    r.name = py::str(item.first);
    r.position = positionArg(item.second);
    out.push_back(std::move(r));
  }
  return out;
}

/** IndexError (Python's, as for a list) for a row or scan id past the end. */
void checkId(std::size_t id, std::size_t size, const char* what) {
  if (id >= size)
    throw py::index_error(std::string(what) + " " + std::to_string(id) + " of " + std::to_string(size));
}

// ---- search results: (ids, distances) arrays, -1 / inf where fewer than k matches ----

py::tuple matchArrays(const std::vector<std::vector<pcl_hfl::retrieval::Match>>& results, int k, float max_distance,
                      bool single) {
  const auto rows = static_cast<py::ssize_t>(results.size());
  py::array_t<std::int64_t> ids({rows, py::ssize_t(k)});
  py::array_t<float> distances({rows, py::ssize_t(k)});
  auto id = ids.mutable_unchecked<2>();
  auto dist = distances.mutable_unchecked<2>();
  for (py::ssize_t q = 0; q < rows; ++q) {
    py::ssize_t j = 0;
    for (const auto& match : results[static_cast<std::size_t>(q)]) {
      if (j == k || !(match.distance <= max_distance)) break;
      id(q, j) = static_cast<std::int64_t>(match.id);
      dist(q, j) = match.distance;
      ++j;
    }
    for (; j < k; ++j) {
      id(q, j) = -1;
      dist(q, j) = std::numeric_limits<float>::infinity();
    }
  }
  if (single) return py::make_tuple(ids[py::int_(0)], distances[py::int_(0)]);
  return py::make_tuple(ids, distances);
}

/** Queries as a C-contiguous (n, d) float32 array; a 1-D one is one query. */
py::array_t<float, py::array::c_style> queriesArg(const py::handle& object, int size, bool& single) {
  auto a = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(object);
  if (!a) throw InvalidInputError("queries must be an array of descriptors");
  single = a.ndim() == 1;
  if (single) a = a.reshape({py::ssize_t(1), a.shape(0)});
  if (a.ndim() != 2 || a.shape(1) != size)
    throw InvalidInputError("queries must have shape (" + std::to_string(size) + ",) or (n, " + std::to_string(size) +
                            "), not " + std::string(py::str(object.attr("shape"))));
  return a;
}

py::tuple searchIndex(const DescriptorIndex& index, const py::handle& queries, int k, float max_distance, bool exact) {
  if (k < 1) throw InvalidInputError("k must be >= 1");
  if (index.size() == 0) throw InvalidInputError("the index is empty");
  bool single = false;
  const auto q = queriesArg(queries, index.getDescriptorSize(), single);
  const auto n = static_cast<std::size_t>(q.shape(0));
  std::vector<std::vector<pcl_hfl::retrieval::Match>> results;
  {
    py::gil_scoped_release unlocked;
    results = exact ? index.searchExact(q.data(), n, k) : index.search(q.data(), n, k);
  }
  return matchArrays(results, k, max_distance, single);
}

IndexParams indexParamsArg(const py::object& params, const py::kwargs& kwargs) {
  IndexParams p = params.is_none() ? optionsFromKwargs<IndexParams>(kwargs, "IndexParams") : params.cast<IndexParams>();
  if (!params.is_none() && kwargs.size())
    throw InvalidInputError("give IndexParams or its keywords, not both");
  pcl_hfl::retrieval::validate(p);
  return p;
}

// ---- verification ----

py::dict verificationDict(const pcl_hfl::MatchVerifier::Verification& v) {
  py::dict d;
  d["verified"] = v.verified;
  d["converged"] = v.converged;
  d["fitness"] = v.fitness;
  d["rmse"] = v.rmse;
  d["constraint"] = v.constraint;
  d["candidate_T_query"] = toArray(Eigen::MatrixXd(v.candidate_T_query));
  d["information"] = toArray(Eigen::MatrixXd(v.information));
  return d;
}

py::object matchCheckObject(const std::optional<pcl_hfl::retrieval::MatchCheck>& c) {
  if (!c) return py::none();
  py::dict d;
  d["verified"] = c->verified;
  d["fitness"] = c->fitness;
  d["rmse"] = c->rmse;
  d["candidate_T_query"] = toArray(Eigen::MatrixXd(c->candidate_T_query));
  d["rank_before"] = c->rank_before;
  return std::move(d);
}

// ---- PlaceRecognizer ----

py::list matchList(const std::vector<pcl_hfl::PlaceRecognizer::Match>& matches) {
  py::list out;
  for (const auto& m : matches) out.append(py::cast(m));
  return out;
}

}  // namespace

void bindRetrieval(py::module_& m) {
  py::class_<IndexParams>(m, "IndexParams",
                          "How an Index searches (docs/retrieval.md): mode 'exact' (float32 L2, the official flat "
                          "index), 'kdtree', 'kmeans' (FLANN, approximate), 'int8' (int8 scan, exact re-ranking) or "
                          "'faiss' (a FAISS structure, exact re-ranking).")
      .def(py::init([](const py::kwargs& kwargs) { return optionsFromKwargs<IndexParams>(kwargs, "IndexParams"); }))
      .def_property(
          "mode", [](const IndexParams& p) { return std::string(pcl_hfl::retrieval::toString(p.mode)); },
          [](IndexParams& p, const std::string& mode) { p.mode = pcl_hfl::retrieval::parseSearchMode(mode); })
      .def_readwrite("kdtree_trees", &IndexParams::kdtree_trees)
      .def_readwrite("kmeans_branching", &IndexParams::kmeans_branching)
      .def_readwrite("kmeans_iterations", &IndexParams::kmeans_iterations)
      .def_readwrite("checks", &IndexParams::checks)
      .def_readwrite("rerank", &IndexParams::rerank)
      .def_readwrite("faiss", &IndexParams::faiss, "faiss: 'ivfpq', 'hnsw' or a FAISS index_factory string")
      .def_readwrite("nprobe", &IndexParams::nprobe)
      .def_readwrite("ef_search", &IndexParams::ef_search)
      .def_readwrite("train_sample", &IndexParams::train_sample)
      .def_readwrite("on_disk", &IndexParams::on_disk)
      .def_readwrite("seed", &IndexParams::seed)
      .def("__repr__", [](const IndexParams& p) {
        return "<pcl_hfl.IndexParams mode=" + std::string(pcl_hfl::retrieval::toString(p.mode)) +
               " kdtree_trees=" + std::to_string(p.kdtree_trees) + " kmeans_branching=" +
               std::to_string(p.kmeans_branching) + " kmeans_iterations=" + std::to_string(p.kmeans_iterations) +
               " checks=" + std::to_string(p.checks) + " rerank=" + std::to_string(p.rerank) + " faiss=" + p.faiss +
               " nprobe=" + std::to_string(p.nprobe) + " ef_search=" + std::to_string(p.ef_search) +
               " train_sample=" + std::to_string(p.train_sample) + " on_disk=" + (p.on_disk ? "True" : "False") +
               " seed=" + std::to_string(p.seed) + ">";
      });

  py::class_<DescriptorIndex>(m, "Index",
                              "A searchable, growable, saveable database of named descriptors (.hfli files, as "
                              "pcl_hfl_index writes them). search() is safe from several threads once built.")
      .def(py::init([](const std::optional<pcl_hfl::io::DescriptorSet>& descriptors, const py::object& params,
                       const py::kwargs& kwargs) {
             auto index = std::make_unique<DescriptorIndex>();
             index->setParams(indexParamsArg(params, kwargs));
             if (descriptors) index->add(*descriptors);
             return index;
           }),
           py::arg("descriptors") = py::none(), py::arg("params") = py::none(),
           "An index of `descriptors` (a DescriptorSet; none: empty, the first add() decides the model), searching "
           "by `params` (IndexParams) or its keywords: Index(db, mode='kdtree', checks=512).")
      .def(
          "add", [](DescriptorIndex& i, const pcl_hfl::io::DescriptorSet& set) { i.add(set); }, py::arg("descriptors"),
          "Appends a DescriptorSet. Raises InvalidInputError (another model or dimension, a name already there); "
          "nothing is added then.")
      .def_property(
          "params", [](const DescriptorIndex& i) { return i.getParams(); },
          [](DescriptorIndex& i, const IndexParams& p) {
            pcl_hfl::retrieval::validate(p);
            i.setParams(p);
          },
          "The search mode and parameters (IndexParams); setting it rebuilds the structures on the next search.")
      .def(
          "build", [](const DescriptorIndex& i) {
            py::gil_scoped_release unlocked;
            i.buildSearchStructure();
          },
          "Builds the current mode's structures now (otherwise the first search does).")
      .def(
          "search",
          [](const DescriptorIndex& i, const py::handle& q, int k, float max_distance) {
            return searchIndex(i, q, k, max_distance, false);
          },
          py::arg("queries"), py::arg("k") = 1, py::arg("max_distance") = std::numeric_limits<float>::infinity(),
          "The k nearest rows of each query: (ids, distances), int64 and float32 arrays of shape (n, k) for (n, d) "
          "queries or (k,) for one (d,) query; L2 distances, closest first; id -1 and distance inf where there are "
          "fewer than k rows, or where a match lies farther than max_distance.")
      .def(
          "search_exact",
          [](const DescriptorIndex& i, const py::handle& q, int k) {
            return searchIndex(i, q, k, std::numeric_limits<float>::infinity(), true);
          },
          py::arg("queries"), py::arg("k") = 1, "search() in exact mode whatever the index's mode (ground truth).")
      .def("__len__", &DescriptorIndex::size)
      .def_property_readonly("descriptor_size", &DescriptorIndex::getDescriptorSize)
      .def_property_readonly("model", [](const DescriptorIndex& i) { return i.getModel(); })
      .def_property_readonly("names",
                             [](const DescriptorIndex& i) {
                               std::vector<std::string> names;
                               for (std::size_t r = 0; r < i.size(); ++r) names.push_back(i.getName(r));
                               return names;
                             })
      .def(
          "name",
          [](const DescriptorIndex& i, std::size_t row) {
            checkId(row, i.size(), "row");
            return i.getName(row);
          },
          py::arg("row"))
      .def(
          "descriptor",
          [](const DescriptorIndex& i, std::size_t row) {
            checkId(row, i.size(), "row");
            const float* d = i.getDescriptor(row);
            return toArray(std::vector<float>(d, d + i.getDescriptorSize()), {i.getDescriptorSize()});
          },
          py::arg("row"), "A copy of one row's descriptor.")
      .def("find", &DescriptorIndex::find, py::arg("name"), "The row of `name`, or None.")
      .def(
          "position",
          [](const DescriptorIndex& i, std::size_t row) {
            checkId(row, i.size(), "row");
            return positionObject(i.getPosition(row));
          },
          py::arg("row"), "(x, y) or (x, y, z) of a row, or None.")
      .def(
          "pose",
          [](const DescriptorIndex& i, std::size_t row) {
            checkId(row, i.size(), "row");
            return poseObject(i.getPosition(row));
          },
          py::arg("row"), "The 4 x 4 pose world_T_entry of a row given one (set_position with a pose, a positions "
                          "CSV with qx,qy,qz,qw, pcl_hfl_index --positions of poses), else None.")
      .def(
          "set_position",
          [](DescriptorIndex& i, std::size_t row, const py::handle& p) {
            checkId(row, i.size(), "row");
            i.setPosition(row, positionArg(p));
          },
          py::arg("row"), py::arg("position"), "position: (x, y), (x, y, z) or a 4 x 4 pose world_T_entry.")
      .def(
          "attach_positions",
          [](DescriptorIndex& i, const py::handle& records) { return i.attachPositions(positionRecordsArg(records)); },
          py::arg("positions"),
          "Positions of the rows named in a CSV file (name,x,y[,z][,qx,qy,qz,qw], as pcl_hfl_index --positions) or "
          "a dict name -> (x, y[, z]) or 4 x 4 pose; returns how many rows got one.")
      .def("memory_bytes", &DescriptorIndex::memoryBytes)
      .def_property_readonly("structure", &DescriptorIndex::describeSearchStructure,
                             "One line on the mode's structure as built by build() or the first search (the FAISS "
                             "index, its lists and code size, on the heap or in the file's mapping); '' in exact mode.")
      .def(
          "save",
          [](const DescriptorIndex& i, const py::handle& path) {
            const std::string file = pathArg(path);
            py::gil_scoped_release unlocked;
            i.save(file);
          },
          py::arg("path"), "Atomic save as .hfli (what pcl_hfl_query reads). Raises IOError.")
      .def_static(
          "load",
          [](const py::handle& path) {
            const std::string file = pathArg(path);
            py::gil_scoped_release unlocked;
            return DescriptorIndex::load(file);
          },
          py::arg("path"), "Maps a .hfli file (pcl_hfl_index's). Raises IOError, FormatError.")
      .def("__repr__", [](const DescriptorIndex& i) {
        return "<pcl_hfl.Index " + std::to_string(i.size()) + " x " + std::to_string(i.getDescriptorSize()) +
               " mode=" + pcl_hfl::retrieval::toString(i.getParams().mode) + ">";
      });

  using Verifier = pcl_hfl::MatchVerifier;
  using VerifierOptions = Verifier::Options;
  py::class_<VerifierOptions>(m, "VerifierOptions",
                              "Geometric verification settings (docs/verification.md); metres and degrees.")
      .def(py::init([](const py::kwargs& kwargs) { return optionsFromKwargs<VerifierOptions>(kwargs, "VerifierOptions"); }))
      .def_property(
          "initial_guess",
          [](const VerifierOptions& o) {
            return std::string(o.initial_guess == Verifier::InitialGuess::kBevCorrelation ? "bev" : "yaw_seeds");
          },
          [](VerifierOptions& o, const std::string& name) {
            if (name == "bev") o.initial_guess = Verifier::InitialGuess::kBevCorrelation;
            else if (name == "yaw_seeds") o.initial_guess = Verifier::InitialGuess::kYawSeeds;
            else throw InvalidInputError("initial_guess must be 'bev' or 'yaw_seeds', not '" + name + "'");
          })
      .def_readwrite("voxel_size", &VerifierOptions::voxel_size)
      .def_readwrite("coarse_voxel_size", &VerifierOptions::coarse_voxel_size)
      .def_readwrite("max_points", &VerifierOptions::max_points)
      .def_readwrite("max_coarse_points", &VerifierOptions::max_coarse_points)
      .def_readwrite("covariance_neighbours", &VerifierOptions::covariance_neighbours)
      .def_readwrite("yaw_step_deg", &VerifierOptions::yaw_step_deg)
      .def_readwrite("bev_cell", &VerifierOptions::bev_cell)
      .def_readwrite("bev_range", &VerifierOptions::bev_range)
      .def_readwrite("max_translation", &VerifierOptions::max_translation)
      .def_readwrite("num_hypotheses", &VerifierOptions::num_hypotheses)
      .def_readwrite("coarse_iterations", &VerifierOptions::coarse_iterations)
      .def_readwrite("coarse_correspondence_distance", &VerifierOptions::coarse_correspondence_distance)
      .def_readwrite("gicp_iterations", &VerifierOptions::gicp_iterations)
      .def_readwrite("max_correspondence_distance", &VerifierOptions::max_correspondence_distance)
      .def_readwrite("inlier_distance", &VerifierOptions::inlier_distance)
      .def_readwrite("min_fitness", &VerifierOptions::min_fitness)
      .def_readwrite("max_rmse", &VerifierOptions::max_rmse)
      .def_readwrite("min_constraint", &VerifierOptions::min_constraint);

  m.def(
      "verify",
      [](const py::handle& query, const py::handle& candidate, const std::optional<VerifierOptions>& options) {
        const Verifier verifier(options.value_or(VerifierOptions()));
        const pcl_hfl::PointMatrix q = PointsArg(query, "query").matrix();
        const pcl_hfl::PointMatrix c = PointsArg(candidate, "candidate").matrix();
        Verifier::Verification v;
        {
          py::gil_scoped_release unlocked;
          v = verifier.verify(q, c);
        }
        return verificationDict(v);
      },
      py::arg("query"), py::arg("candidate"), py::arg("options") = py::none(),
      "Registers the query cloud to the candidate cloud (sensor frames, z up): {'verified', 'converged', "
      "'fitness', 'rmse', 'constraint', 'candidate_T_query' (4x4: maps query points into the candidate's frame), "
      "'information' (6x6)}. Raises InvalidInputError (empty, non-finite, fewer than 10 points after voxelisation).");

  using Recognizer = pcl_hfl::PlaceRecognizer;
  py::class_<Recognizer::Match>(m, "Match", "One candidate place of PlaceRecognizer.query, closest first.")
      .def_readonly("id", &Recognizer::Match::id, "the scan id add_scan returned")
      .def_readonly("name", &Recognizer::Match::name)
      .def_readonly("distance", &Recognizer::Match::distance, "L2 distance between the descriptors")
      .def_property_readonly(
          "position", [](const Recognizer::Match& mt) { return positionObject(mt.position); },
          "(x, y[, z]) when the scan was added with one, else None")
      .def_property_readonly(
          "pose", [](const Recognizer::Match& mt) { return poseObject(mt.position); },
          "world_T_scan (4 x 4) when the scan was added with a pose, else None")
      .def_property_readonly(
          "world_T_query", [](const Recognizer::Match& mt) { return poseObject(mt.world_T_query); },
          "with verify=True, for a verified match of a scan added with a pose: the query's pose in the map frame "
          "(4 x 4, world_T_scan @ candidate_T_query), else None")
      .def_property_readonly(
          "verification", [](const Recognizer::Match& mt) { return matchCheckObject(mt.verification); },
          "with verify=True: {'verified', 'fitness', 'rmse', 'candidate_T_query' (4x4), 'rank_before'}, else None")
      .def("__repr__", [](const Recognizer::Match& mt) {
        return "<pcl_hfl.Match id=" + std::to_string(mt.id) + " name='" + mt.name +
               "' distance=" + std::to_string(mt.distance) + ">";
      });

  py::class_<Recognizer>(m, "PlaceRecognizer",
                         "A growing map of scans: add each scan (with its position when known), ask which earlier "
                         "scans look like a new one, verify by registration, save and reload. One thread adds and "
                         "queries (queries alone are safe once nothing is being added).")
      .def(py::init([](const std::string& preset, const py::object& config, const py::object& weights,
                       bool random_weights, std::uint64_t seed, std::optional<int> octree_depth,
                       std::optional<bool> normalize, std::optional<std::string> coordinates,
                       std::optional<double> crop_radius, const std::string& precision, std::optional<int> threads,
                       const std::optional<IndexParams>& index, int batch_size, int exclude_recent, int top_k,
                       float max_distance, bool verify, int verify_k,
                       const std::optional<VerifierOptions>& verification) {
             Recognizer::Options o;
             o.model = modelSourceFromArgs(preset, config, weights, random_weights, seed, octree_depth, normalize,
                                           coordinates, crop_radius, precision, threads);
             if (index) o.index = *index;
             o.batch_size = batch_size;
             o.exclude_recent = exclude_recent;
             o.top_k = top_k;
             o.max_distance = max_distance;
             o.verify = verify;
             o.verify_k = verify_k;
             if (verification) o.verification = *verification;
             py::gil_scoped_release unlocked;
             return std::make_unique<Recognizer>(o);
           }),
           MODEL_SOURCE_PY_ARGS, py::arg("index") = py::none(), py::arg("batch_size") = 1,
           py::arg("exclude_recent") = 0, py::arg("top_k") = 1,
           py::arg("max_distance") = std::numeric_limits<float>::infinity(), py::arg("verify") = false,
           py::arg("verify_k") = 10, py::arg("verification") = py::none(),
           "The model keywords are Model's. index: IndexParams; exclude_recent: the last N added scans are never "
           "candidates (loop closure); top_k: matches returned by default; max_distance: farther matches dropped; "
           "verify: register the best verify_k candidates of each query and re-rank them verified first (scans "
           "added meanwhile keep a voxelised copy of their points); verification: VerifierOptions.")
      .def(
          "describe",
          [](const Recognizer& r, const py::handle& points) {
            const pcl_hfl::PointMatrix p = PointsArg(points).matrix();
            std::vector<float> d;
            {
              py::gil_scoped_release unlocked;
              d = r.describe(p);
            }
            return toArray(std::move(d), {r.getDescriptorSize()});
          },
          py::arg("points"), "The descriptor of one (N, 3) cloud (as Model.describe).")
      .def(
          "add_scan",
          [](Recognizer& r, const py::handle& points, const py::object& position, const std::string& name) {
            const pcl_hfl::PointMatrix p = PointsArg(points).matrix();
            const auto pos = optionalPositionArg(position);
            py::gil_scoped_release unlocked;
            return r.addScan(p, pos, name);
          },
          py::arg("points"), py::arg("position") = py::none(), py::arg("name") = "",
          "Adds a scan; returns its id (0, 1, 2, ...). position: (x, y[, z]) or its 4 x 4 pose world_T_scan (then "
          "verified queries give Match.world_T_query); an empty name becomes 'scan<id>'.")
      .def(
          "add_scans",
          [](Recognizer& r, const py::sequence& clouds, const std::vector<std::string>& names) {
            std::vector<pcl_hfl::PointMatrix> matrices;
            for (const auto& c : clouds) matrices.push_back(PointsArg(c).matrix());
            py::gil_scoped_release unlocked;
            return r.addScans(matrices, names);
          },
          py::arg("clouds"), py::arg("names") = std::vector<std::string>(),
          "Adds many scans in octree batches of batch_size; all or nothing. Returns their ids.")
      .def(
          "add_descriptor",
          [](Recognizer& r, const py::handle& descriptor, const py::object& position, const std::string& name) {
            return r.addDescriptor(descriptorArg(descriptor, r.getDescriptorSize()), optionalPositionArg(position),
                                   name);
          },
          py::arg("descriptor"), py::arg("position") = py::none(), py::arg("name") = "")
      .def(
          "query",
          [](const Recognizer& r, const py::handle& points, int k) {
            const pcl_hfl::PointMatrix p = PointsArg(points).matrix();
            std::vector<Recognizer::Match> matches;
            {
              py::gil_scoped_release unlocked;
              matches = r.query(p, k);
            }
            return matchList(matches);
          },
          py::arg("points"), py::arg("k") = 0,
          "The best matches (list of Match) of a cloud among the scans added so far; k <= 0: top_k. The cloud is "
          "not added.")
      .def(
          "query_descriptor",
          [](const Recognizer& r, const py::handle& descriptor, int k) {
            const std::vector<float> d = descriptorArg(descriptor, r.getDescriptorSize());
            std::vector<Recognizer::Match> matches;
            {
              py::gil_scoped_release unlocked;
              matches = r.queryDescriptor(d, k);
            }
            return matchList(matches);
          },
          py::arg("descriptor"), py::arg("k") = 0)
      .def("__len__", &Recognizer::size)
      .def_property_readonly("descriptor_size", &Recognizer::getDescriptorSize)
      .def_property_readonly("identity", [](const Recognizer& r) { return r.getModelIdentity(); })
      .def(
          "name",
          [](const Recognizer& r, std::size_t id) {
            checkId(id, r.size(), "scan");
            return r.getName(id);
          },
          py::arg("id"))
      .def("find", &Recognizer::find, py::arg("name"), "The id of the scan called `name`, or None.")
      .def(
          "position",
          [](const Recognizer& r, std::size_t id) {
            checkId(id, r.size(), "scan");
            return positionObject(r.getPosition(id));
          },
          py::arg("id"))
      .def(
          "pose",
          [](const Recognizer& r, std::size_t id) {
            checkId(id, r.size(), "scan");
            return poseObject(r.getPosition(id));
          },
          py::arg("id"), "world_T_scan (4 x 4) of a scan added with a pose, else None.")
      .def(
          "set_position",
          [](Recognizer& r, std::size_t id, const py::handle& p) {
            checkId(id, r.size(), "scan");
            r.setPosition(id, positionArg(p));
          },
          py::arg("id"), py::arg("position"))
      .def(
          "save",
          [](const Recognizer& r, const py::handle& dir) {
            const std::string d = pathArg(dir);
            py::gil_scoped_release unlocked;
            r.save(d);
          },
          py::arg("dir"), "Saves the map into a directory atomically (readable by pcl_hfl_query). Raises IOError.")
      .def(
          "load",
          [](Recognizer& r, const py::handle& dir) {
            const std::string d = pathArg(dir);
            py::gil_scoped_release unlocked;
            r.load(d);
          },
          py::arg("dir"),
          "Replaces the map with a saved one. Raises ModelError (made by another model), IOError, FormatError.")
      .def_static(
          "open",
          [](const py::handle& dir) {
            const std::string d = pathArg(dir);
            py::gil_scoped_release unlocked;
            auto r = std::make_unique<Recognizer>(Recognizer::loadOptions(d));
            r->load(d);
            return r;
          },
          py::arg("dir"), "A recognizer with the options and the model a map was saved with, and that map.");
}

}  // namespace pcl_hfl_python
