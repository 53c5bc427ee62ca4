// SPDX-License-Identifier: BSD-3-Clause
// pcl_hfl_loops: the loop closures of one recording (a sequence of keyframes) for a SLAM back end.
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/features/descriptor_pipeline.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/verification/loop_closure_detector.h>
#include <pcl_hfl/verification/loop_closure_files.h>

#include "model_tool_options.h"
#include "progress.h"

namespace po = boost::program_options;
namespace fs = std::filesystem;
namespace ds = pcl_hfl::datasets;
using namespace pcl_hfl_tools;

namespace {

const char* kTool = "pcl_hfl_loops";

const char* kUsage =
    "Usage: pcl_hfl_loops [options] SEQUENCE OUT_DIR\n"
    "Finds the loop closures of one recording: describes its keyframes in order, compares each with the keyframes\n"
    "at least --min-travel metres back along the trajectory (or --min-time-gap seconds back, when it has no\n"
    "poses), verifies the nearest --candidates by registration and keeps the best verified one. SEQUENCE is a\n"
    "folder in a sequence layout (scans/NNNNNN.pcd + KITTI poses + times.txt; --layout, docs/datasets.md), e.g.\n"
    "one written by pcl_hfl_dataset import rosbag. Without its pose file, time alone decides.\n"
    "Writes OUT_DIR/closures.tsv (query, match, descriptor distance, fitness, match_T_query), closures.g2o\n"
    "(VERTEX_SE3:QUAT per keyframe, EDGE_SE3:QUAT per closure with the registration's information matrix) and\n"
    "closures.png (the trajectory from above, the closures drawn); --evaluate also scores the closures against\n"
    "the sequence's own poses (a closure is right within --max-error-m / --max-error-deg).\n"
    "Exit status: 0 done, 1 failure, 2 bad usage.\n"
    "Example: pcl_hfl_loops --poses optimized_poses.txt --evaluate hku_livox_loop1 loops/\n"
    "Options";

int run(int argc, char** argv) {
  ModelOptions model_opts;
  ds::LayoutOptions lo;
  std::string layout_name = "sequence";
  std::vector<std::string> positional;
  pcl_hfl::LoopClosureDetector::Options o;
  o.min_time_gap = -1.0;  // unset: 0 with poses, 30 s without
  pcl_hfl::LoopClosureScoreOptions score_options;
  bool evaluate = false, quiet = false;
  po::options_description opts(kUsage);
  opts.add_options()("help,h", "this help")
      ("layout", po::value(&layout_name)->default_value(layout_name), "sequence | mulran | kitti")
      ("min-travel", po::value(&o.min_travel)->default_value(o.min_travel),
       "metres along the trajectory between a keyframe and those it may close with")
      ("min-time-gap", po::value(&o.min_time_gap),
       "seconds between them (default: 0 with poses, 30 without)")
      ("candidates", po::value(&o.candidates)->default_value(o.candidates),
       "nearest eligible keyframes (by descriptor) verified per keyframe")
      ("max-drift", po::value(&o.max_drift)->default_value(o.max_drift),
       "a closure's registered position may differ from the poses' by this fraction of the travel between its "
       "keyframes (+ --drift-floor m)")
      ("drift-floor", po::value(&o.drift_floor)->default_value(o.drift_floor), "m, see --max-drift")
      ("max-distance", po::value(&o.max_distance), "descriptor distance beyond which nothing is verified")
      ("min-fitness", po::value(&o.verification.min_fitness)->default_value(o.verification.min_fitness),
       "inlier fraction a verified closure needs")
      ("evaluate", po::bool_switch(&evaluate), "score the closures against the sequence's poses")
      ("max-error-m", po::value(&score_options.max_translation_error)->default_value(2.0),
       "--evaluate: translation error of a right closure (m)")
      ("max-error-deg", po::value(&score_options.max_rotation_error_deg)->default_value(5.0),
       "--evaluate: rotation error of a right closure (deg)")
      ("revisit-radius", po::value(&score_options.revisit_radius)->default_value(score_options.revisit_radius),
       "--evaluate: a keyframe within this distance (m) of an eligible earlier one is a revisit")
      ("quiet,q", po::bool_switch(&quiet), "no progress bar")
      ("args", po::value(&positional)->multitoken(), "SEQUENCE OUT_DIR (positional)");
  opts.add(layoutDescription(lo));
  opts.add(modelOptionsDescription(model_opts));
  po::variables_map vm;
  if (!parseCommandLine(argc, argv, opts, vm, "args")) return kExitOk;
  if (positional.size() != 2) throw po::error("expected SEQUENCE OUT_DIR");
  const std::string &dir = positional[0], &out_dir = positional[1];
  const ds::SequenceLayout layout = ds::parseSequenceLayout(layout_name);
  if (layout != ds::SequenceLayout::kSequence && layout != ds::SequenceLayout::kKitti)
    throw po::error("--layout must be sequence, mulran or kitti");

  lo.poses_optional = true;
  const ds::Sequence sequence = ds::readSequence(dir, layout, lo);
  const bool has_poses = sequence.has_poses;
  if (!has_poses) {
    if (evaluate) throw po::error("--evaluate needs the sequence's poses, and '" + dir + "' has no pose file");
    logInfo(std::string(kTool) + ": '" + dir + "' has no pose file: closures by time gap alone");
  }
  if (o.min_time_gap < 0.0) o.min_time_gap = has_poses ? 0.0 : 30.0;
  const pcl_hfl::LoadedModel loaded = pcl_hfl::loadModel(toModelSource(model_opts));
  pcl_hfl::DescriptorPipeline pipeline(loaded.model);
  pipeline.setPreprocessing(loaded.preprocessing);
  std::unique_ptr<pcl_hfl::LoopClosureDetector> detector;
  try {  // the options' values: bad usage
    detector = std::make_unique<pcl_hfl::LoopClosureDetector>(pipeline.getDescriptorSize(), o);
  } catch (const pcl_hfl::InvalidInputError& e) {
    throw po::error(e.what());
  }
  fs::create_directories(out_dir);

  std::vector<std::string> names;
  std::vector<Eigen::Isometry3d> poses;
  ProgressBar progress(sequence.size(), !quiet, kTool);
  const Stopwatch clock;
  for (std::size_t i = 0; i < sequence.size(); ++i) {
    const ds::SequenceFrame& f = sequence.frames[i];
    const pcl_hfl::io::LoadedCloud cloud = sequence.loadFrame(i);
    // A re-centred cloud goes back to its own frame: the verifier's poses are between the sensors.
    pcl_hfl::PointMatrix points = cloud.points;
    points.rowwise() += cloud.origin.transpose().cast<pcl_hfl::PointMatrix::Scalar>();
    const std::vector<float> descriptor = pipeline.describeBatch({pipeline.prepare(points)});
    pcl_hfl::LoopClosureDetector::Keyframe k;
    if (has_poses) k.pose = f.pose;
    k.time = f.time;
    if (const auto c = detector->add(descriptor, points, k))
      progress.message(std::string(kTool) + ": closure " + std::to_string(c->query) + " -> " +
                       std::to_string(c->match) + " (fitness " + std::to_string(c->verification.fitness) + ")");
    names.push_back(fs::path(f.file).filename().string());
    if (has_poses) poses.push_back(f.pose);
    progress.update(i + 1);
  }
  progress.finish();
  const double seconds = clock.seconds();

  const auto& closures = detector->getClosures();
  pcl_hfl::io::writeLoopClosuresTsv((fs::path(out_dir) / "closures.tsv").string(), closures, names);
  pcl_hfl::io::writeLoopClosuresG2o((fs::path(out_dir) / "closures.g2o").string(), closures, poses);
  std::vector<bool> correct;
  std::string summary = std::to_string(closures.size()) + " closures over " + std::to_string(sequence.size()) +
                        " keyframes, " + std::to_string(1000.0 * seconds / static_cast<double>(sequence.size())) +
                        " ms per keyframe";
  if (evaluate) {
    const pcl_hfl::LoopClosureScore s = pcl_hfl::scoreLoopClosures(*detector, poses, score_options);
    correct = s.correct_closures;
    summary += "; right " + std::to_string(s.correct) + " of " + std::to_string(s.closures) + " (precision " +
               std::to_string(s.precision()) + "), revisits found " + std::to_string(s.recalled) + " of " +
               std::to_string(s.revisits) + " (recall " + std::to_string(s.recall()) + ")";
  }
  if (has_poses)
    pcl_hfl::io::writeLoopClosureMap((fs::path(out_dir) / "closures.png").string(), closures, poses, correct,
                                     "LOOP CLOSURES, " + sequence.name);
  logInfo(std::string(kTool) + ": " + summary);
  return kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  return runTool(kTool, [&] { return run(argc, argv); });
}
