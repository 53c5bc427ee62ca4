// SPDX-License-Identifier: BSD-3-Clause
// Model: a loaded network and its preprocessing, describing numpy clouds exactly as pcl_hfl_describe describes PCD
// files (the same DescriptorPipeline calls); describe_files: the tool's job itself.
#include <chrono>
#include <memory>
#include <optional>

#include <pcl_hfl/data_files.h>
#include <pcl_hfl/features/describe_job.h>
#include <pcl_hfl/features/descriptor_pipeline.h>
#include <pcl_hfl/model/model_loading.h>

#include "bindings.h"
#include "model_source.h"

namespace pcl_hfl_python {

namespace {

class Model {
 public:
  explicit Model(pcl_hfl::ModelSource source) : source_(std::move(source)) {
    {
      py::gil_scoped_release unlocked;
      loaded_ = pcl_hfl::loadModel(source_);
    }
    pipeline_ = std::make_unique<pcl_hfl::DescriptorPipeline>(loaded_.model);
    pipeline_->setPreprocessing(loaded_.preprocessing);
  }

  const pcl_hfl::ModelSource& source() const { return source_; }
  const pcl_hfl::io::ModelIdentity& identity() const { return loaded_.identity; }
  const pcl_hfl::PreprocessingOptions& preprocessing() const { return pipeline_->getPreprocessing(); }
  int descriptorSize() const { return pipeline_->getDescriptorSize(); }
  const pcl_hfl::ModelConfig& config() const { return pipeline_->getModel().getConfig(); }

  // pcl_hfl_describe's steps for one cloud (describe_job.cpp): prepare, then one octree batch of it.
  py::array_t<float> describe(const py::handle& points) const {
    const PointsArg arg(points);
    std::vector<float> d;
    {
      py::gil_scoped_release unlocked;
      d = pipeline_->describeBatch({pipeline_->prepare(arg.view())});
    }
    return toArray(std::move(d), {descriptorSize()});
  }

  py::array_t<float> describeBatch(const py::sequence& clouds, int batch_size) const {
    if (batch_size < 1) throw pcl_hfl::InvalidInputError("the batch size must be >= 1");
    std::vector<PointsArg> args;
    args.reserve(clouds.size());
    for (const auto& c : clouds) args.emplace_back(c);
    std::vector<float> d;
    const std::size_t n = args.size();
    {
      py::gil_scoped_release unlocked;
      std::vector<pcl_hfl::PointMatrix> prepared;
      prepared.reserve(n);
      for (std::size_t i = 0; i < n; ++i) {
        try {
          prepared.push_back(pipeline_->prepare(args[i].view()));
        } catch (const pcl_hfl::InvalidInputError& e) {
          throw pcl_hfl::InvalidInputError("cloud " + std::to_string(i) + ": " + e.what());
        }
      }
      if (n) d = pipeline_->describe(prepared, batch_size);
    }
    return toArray(std::move(d), {static_cast<py::ssize_t>(n), descriptorSize()});
  }

  /** Seconds per describe() of \p points, timed in C++ around the library calls alone (no argument conversion, no
   *  GIL): the baseline the binding's overhead is measured against (bench/python_overhead.py). */
  double timeDescribe(const py::handle& points, int repeats) const {
    if (repeats < 1) throw pcl_hfl::InvalidInputError("repeats must be >= 1");
    const PointsArg arg(points);
    py::gil_scoped_release unlocked;
    const auto start = std::chrono::steady_clock::now();
    for (int i = 0; i < repeats; ++i) pipeline_->describeBatch({pipeline_->prepare(arg.view())});
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() / repeats;
  }

  py::array_t<float> prepare(const py::handle& points) const {
    const PointsArg arg(points);
    pcl_hfl::PointMatrix prepared;
    {
      py::gil_scoped_release unlocked;
      prepared = pipeline_->prepare(arg.view());
    }
    return toArray(prepared);
  }

 private:
  pcl_hfl::ModelSource source_;
  pcl_hfl::LoadedModel loaded_;
  std::unique_ptr<pcl_hfl::DescriptorPipeline> pipeline_;
};

py::dict summaryDict(const pcl_hfl::DescribeJobSummary& s, std::vector<std::string> messages) {
  py::dict d;
  d["done"] = s.done;
  d["skipped"] = s.skipped;
  d["failed"] = s.failed;
  d["model_seconds"] = s.model_seconds;
  d["seconds"] = s.seconds;
  d["messages"] = std::move(messages);
  return d;
}

}  // namespace

void bindModel(py::module_& m) {
  py::enum_<pcl_hfl::CoordinateSystem>(m, "CoordinateSystem")
      .value("CARTESIAN", pcl_hfl::CoordinateSystem::Cartesian)
      .value("CYLINDRICAL", pcl_hfl::CoordinateSystem::Cylindrical);
  py::class_<pcl_hfl::PreprocessingOptions>(m, "PreprocessingOptions",
                                            "The preprocessing a model applies before its octree (read-only here: "
                                            "set it through the Model's normalize / coordinates / crop_radius).")
      .def_readonly("normalize", &pcl_hfl::PreprocessingOptions::normalize)
      .def_property_readonly("coordinates",
                             [](const pcl_hfl::PreprocessingOptions& o) { return pcl_hfl::toString(o.coordinates); })
      .def_readonly("crop_radius", &pcl_hfl::PreprocessingOptions::crop_radius)
      .def_property_readonly("yaw_alignment",
                             [](const pcl_hfl::PreprocessingOptions& o) { return pcl_hfl::toString(o.yaw_alignment); })
      .def_property_readonly(
          "normalization_centre",
          [](const pcl_hfl::PreprocessingOptions& o) { return pcl_hfl::toString(o.normalization_centre); },
          "'bbox' (the official bounding-box centre) or 'sensor' (the cloud's origin, scaled by the crop radius)")
      .def("__repr__", [](const pcl_hfl::PreprocessingOptions& o) {
        return "<pcl_hfl.PreprocessingOptions normalize=" + std::string(o.normalize ? "True" : "False") +
               " normalization_centre=" + pcl_hfl::toString(o.normalization_centre) +
               " coordinates=" + pcl_hfl::toString(o.coordinates) + " crop_radius=" + std::to_string(o.crop_radius) +
               " yaw_alignment=" + pcl_hfl::toString(o.yaw_alignment) + ">";
      });

  py::class_<Model>(m, "Model",
                    "A HOTFormerLoc network with its weights and preprocessing. describe() gives the descriptors "
                    "pcl_hfl_describe writes, bit for bit, for the same points and model options. Thread-safe: "
                    "describe from several Python threads at once (the GIL is released while computing).")
      .def(py::init([](const std::string& preset, const py::object& config, const py::object& weights,
                       bool random_weights, std::uint64_t seed, std::optional<int> octree_depth,
                       std::optional<bool> normalize, std::optional<std::string> coordinates,
                       std::optional<double> crop_radius, const std::string& precision, std::optional<int> threads) {
             return std::make_unique<Model>(modelSourceFromArgs(preset, config, weights, random_weights, seed,
                                                                octree_depth, normalize, coordinates, crop_radius,
                                                                precision, threads));
           }),
           MODEL_SOURCE_PY_ARGS,
           "preset: a shipped preset ('default', 'cs-wild-places', ... see presets()) or config: an official [MODEL] "
           ".cfg file instead; weights: a .pth / .ckpt file (default: the config's own); random_weights with seed: "
           "seeded random weights, for pipeline tests. octree_depth, normalize, coordinates ('cartesian' / "
           "'cylindrical'), crop_radius (m): overrides of the config's inference settings, as pcl_hfl_describe's "
           "--octree-depth, --normalize/--no-normalize, --coordinates, --crop-radius. precision: 'fp32' or 'bf16'. "
           "threads: set_num_threads(threads) for the whole process (None leaves it). Raises ModelError, IOError, "
           "FormatError, InvalidInputError.")
      .def("describe", &Model::describe, py::arg("points"),
           "The (descriptor_size,) float32 global descriptor of one cloud: an (N, 3) (or (N, k >= 3), extra columns "
           "ignored) float32 or float64 array of x, y, z in the sensor frame. float32 rows are read in place. Raises "
           "InvalidInputError for an empty cloud, NaN/Inf coordinates, nothing left after preprocessing, a bad "
           "shape or dtype.")
      .def("describe_batch", &Model::describeBatch, py::arg("clouds"), py::arg("batch_size") = 1,
           "(len(clouds), descriptor_size) descriptors of a list of clouds. batch_size 1 (default): each equals "
           "describe(); > 1 runs octree batches as the official evaluation chunks them (pcl_hfl_describe "
           "--batch-size): descriptors then depend on their batch mates.")
      .def("prepare", &Model::prepare, py::arg("points"),
           "The preprocessed points the octree is built from (crop, normalization, unit-box mask, coordinates).")
      .def("_time_describe", &Model::timeDescribe, py::arg("points"), py::arg("repeats") = 1,
           "Seconds per describe() timed inside C++ (the baseline of the binding's overhead; for benchmarks).")
      .def_property_readonly("descriptor_size", &Model::descriptorSize)
      .def_property_readonly("identity", [](const Model& mo) { return mo.identity(); }, "The ModelIdentity recorded in .desc and .hfli files.")
      .def_property_readonly("preprocessing", [](const Model& mo) { return mo.preprocessing(); })
      .def_property_readonly("octree_depth", [](const Model& mo) { return mo.config().octree_depth; })
      .def_property_readonly("options", [](const Model& mo) { return modelSourceDict(mo.source()); },
                             "The keyword arguments that rebuild this model (for worker processes).")
      .def("__repr__", [](const Model& mo) { return "<pcl_hfl.Model " + mo.identity().toString() + ">"; });

  m.def("presets", &pcl_hfl::presetNames, "The names of the shipped model presets.");

  m.def(
      "describe_targets",
      [](const std::vector<py::object>& inputs, const py::object& output, bool combine, const std::string& format) {
        std::vector<std::string> paths;
        for (const auto& p : inputs) paths.push_back(pathArg(p));
        pcl_hfl::DescribeJobOptions options;
        options.format = pcl_hfl::io::parseDescriptorFileFormat(format);
        options.combine = combine;
        return pcl_hfl::DescribeJob(pcl_hfl::ModelSource(), std::move(paths), pathArg(output), options).getTargets();
      },
      py::arg("inputs"), py::arg("output"), py::arg("combine") = false, py::arg("format") = "desc",
      "The file describe_files (and pcl_hfl_describe) writes for each input, without loading a model. Raises "
      "InvalidInputError for a layout that cannot be (two inputs writing one file, several inputs without an "
      "existing output directory).");

  m.def(
      "describe_files",
      [](const std::vector<py::object>& inputs, const py::object& output, const py::dict& model, bool combine,
         const std::string& format, bool resume, int batch_size) {
        std::vector<std::string> paths;
        for (const auto& p : inputs) paths.push_back(pathArg(p));
        pcl_hfl::DescribeJobOptions options;
        options.format = pcl_hfl::io::parseDescriptorFileFormat(format);
        options.combine = combine;
        options.resume = resume;
        options.batch_size = batch_size;
        pcl_hfl::DescribeJob job(modelSourceFromDict(model), std::move(paths), pathArg(output), options);
        std::vector<std::string> messages;
        pcl_hfl::DescribeJobSummary summary;
        {
          py::gil_scoped_release unlocked;
          pcl_hfl::DescribeJobHooks hooks;
          hooks.message = [&messages](const std::string& line) { messages.push_back(line); };
          summary = job.run(hooks);
        }
        return summaryDict(summary, std::move(messages));
      },
      py::arg("inputs"), py::arg("output"), py::arg("model") = py::dict(), py::arg("combine") = false,
      py::arg("format") = "desc", py::arg("resume") = false, py::arg("batch_size") = 1,
      "pcl_hfl_describe's job: PCD files -> descriptor files, the same files the tool writes. output: a directory "
      "(one <name>.desc per input), or one file for a single input or with combine=True. model: Model.options (or "
      "the keyword arguments of Model). resume: skip inputs whose valid output of the same model exists. Returns "
      "{'done', 'skipped', 'failed', 'model_seconds', 'seconds', 'messages'}: an input that cannot be read or "
      "described is counted as failed, with its 'error: <file>: why' line in messages.");
}

}  // namespace pcl_hfl_python
