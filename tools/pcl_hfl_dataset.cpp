// SPDX-License-Identifier: BSD-3-Clause
// pcl_hfl_dataset: the CS-Wild-Places data protocol on any lidar data (docs/datasets.md): submaps, ground removal,
// voxels, public layouts, region splits and the official pickles. Argument parsing only; the work is in
// pcl_hfl/datasets and pcl_hfl/filters.
#include <cstdio>
#include <limits>
#include <filesystem>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <boost/program_options.hpp>

#include <pcl_hfl/bags/bag_import.h>
#include <pcl_hfl/bags/bag_reader.h>
#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/datasets/official_pickles.h>
#include <pcl_hfl/datasets/regions.h>
#include <pcl_hfl/datasets/sequence.h>
#include <pcl_hfl/datasets/submap_generator.h>
#include <pcl_hfl/datasets/tiled_map.h>
#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/pcd_reader.h>
#include <pcl_hfl/io/pcd_writer.h>
#include <pcl_hfl/threading.h>

#include "progress.h"
#include "tool_common.h"

namespace po = boost::program_options;
namespace fs = std::filesystem;
namespace ds = pcl_hfl::datasets;
using namespace pcl_hfl_tools;

namespace {

const char* kTool = "pcl_hfl_dataset";

const char* kUsage =
    "Usage: pcl_hfl_dataset COMMAND [options]   (pcl_hfl_dataset COMMAND -h for each)\n"
    "The CS-Wild-Places data protocol on any lidar data (docs/datasets.md).\n"
    "Commands:\n"
    "  submaps ground DIR   ground submaps of a sequence: scans aggregated around samples, 30 m, CSF, voxels\n"
    "  submaps aerial       aerial submaps on a 10 m grid over a tiled map (tiles.csv) or PCD map files\n"
    "  ground PCD...        CSF ground removal of clouds\n"
    "  voxel PCD...         Open3D-style voxel downsampling (and PointNetVLAD normalization) of clouds\n"
    "  import LAYOUT DIR    a manifest of a public layout (sequence, mulran, kitti, wild-places, cs-wild-places,\n"
    "                       pointnetvlad), optionally converted to another layout\n"
    "  import rosbag BAG    a ROS 1 .bag or ROS 2 .db3 recording -> a sequence (clouds, poses, times)\n"
    "  split MANIFEST...    train/val/database/query manifests by test and validation regions\n"
    "  pickles              official training and evaluation pickles from manifests, or manifests from pickles\n"
    "Exit status: 0 done, 1 failure, 2 bad usage, 3 some inputs failed (ground, voxel).";

// ---- shared option groups ----------------------------------------------------------------------------------

struct CsfOptions {
  pcl_hfl::ClothSimulationOptions params = pcl_hfl::ClothSimulationOptions::hotFormerLoc();
  bool no_slope_smoothing = false;
};

po::options_description csfDescription(CsfOptions& o) {
  po::options_description d("Ground removal (CSF; defaults: HOTFormerLoc's)");
  d.add_options()
      ("cloth-resolution", po::value(&o.params.cloth_resolution)->default_value(o.params.cloth_resolution), "m")
      ("rigidness", po::value(&o.params.rigidness)->default_value(o.params.rigidness), "0..14")
      ("class-threshold", po::value(&o.params.class_threshold)->default_value(o.params.class_threshold), "m")
      ("csf-iterations", po::value(&o.params.iterations)->default_value(o.params.iterations), "time steps")
      ("no-slope-smoothing", po::bool_switch(&o.no_slope_smoothing), "turn off bSloopSmooth");
  return d;
}

pcl_hfl::ClothSimulationOptions csfParams(const CsfOptions& o) {
  pcl_hfl::ClothSimulationOptions p = o.params;
  p.slope_smoothing = !o.no_slope_smoothing;
  p.validate();
  return p;
}

void setThreads(int threads) {
  if (threads < 0) throw po::error("--threads must be >= 0");
  pcl_hfl::setNumThreads(threads);
}

struct ProcessingOptions {
  ds::SubmapProcessing p;
  bool keep_ground = false;
  CsfOptions csf;
};

po::options_description processingDescription(ProcessingOptions& o) {
  po::options_description d("Submap pipeline (defaults: the paper's)");
  d.add_options()
      ("radius", po::value(&o.p.radius)->default_value(o.p.radius), "horizontal radius in the submap frame (m)")
      ("min-points", po::value(&o.p.min_points)->default_value(o.p.min_points),
       "drop submaps with fewer points after CSF and after the voxels")
      ("voxel", po::value(&o.p.voxel_size)->default_value(o.p.voxel_size), "voxel leaf (m); 0 = none")
      ("keep-ground", po::bool_switch(&o.keep_ground), "skip the CSF ground removal")
      ("pnv-normalize", po::bool_switch(&o.p.pointnetvlad_normalize),
       "store PointNetVLAD-normalized points (spec 7 step 6)");
  d.add(csfDescription(o.csf));
  return d;
}

// Progress on stderr (ProgressBar: a bar on a terminal, plain lines in logs); made once the plan's size is known.
std::function<void(std::size_t, std::size_t)> progressReporter(bool quiet) {
  if (quiet) return nullptr;
  auto bar = std::make_shared<std::unique_ptr<ProgressBar>>();
  return [bar](std::size_t done, std::size_t total) {
    if (!*bar) *bar = std::make_unique<ProgressBar>(total, true, kTool);
    (*bar)->update(done);
    if (done == total) (*bar)->finish();
  };
}

/** The positional arguments of `submaps KIND [DIR]` and `import LAYOUT DIR`: \p names of them, the later optional
 *  from \p required on. \throws po::error for too many or too few. */
std::vector<std::string> positionals(const std::vector<std::string>& given, const std::vector<std::string>& names,
                                     std::size_t required) {
  if (given.size() < required || given.size() > names.size()) {
    std::string list;
    for (const auto& n : names) list += " " + n;
    throw po::error("expected the arguments" + list);
  }
  std::vector<std::string> out = given;
  out.resize(names.size());
  return out;
}

std::vector<ds::Region> collectRegions(const std::vector<std::string>& texts, const std::string& file) {
  std::vector<ds::Region> out = file.empty() ? std::vector<ds::Region>() : ds::readRegions(file);
  for (const auto& t : texts) out.push_back(ds::Region::parse(t));
  return out;
}

std::vector<std::string> splitList(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}

// Manifests read from anywhere and written elsewhere keep working: their paths become absolute.
ds::DatasetManifest readManifests(const std::vector<std::string>& paths) {
  ds::DatasetManifest all;
  for (const auto& p : paths) {
    auto m = ds::DatasetManifest::fromCsv(p);
    for (auto& e : m.entries) {
      e.file = fs::absolute(e.file).lexically_normal().string();
      all.entries.push_back(std::move(e));
    }
  }
  return all;
}

void makeDirectory(const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw pcl_hfl::IOError("cannot create '" + dir + "': " + ec.message());
}

void reportSubmaps(const ds::SubmapReport& r, const std::string& out) {
  char line[400];
  std::snprintf(line, sizeof line,
                "%s: %zu submaps planned, %zu written, %zu kept from an earlier run, dropped: %zu empty, %zu too few "
                "after CSF, %zu too few after voxels; %zu inputs read, at most %zu input points held; %.1f s "
                "(%.2f submaps/s); manifest %s/submaps.csv",
                kTool, r.planned, r.written, r.existing, r.empty, r.too_few_after_ground, r.too_few_after_voxels,
                r.inputs_loaded, r.peak_points_held, r.seconds, r.seconds > 0 ? (r.written + r.too_few_after_ground +
                r.too_few_after_voxels + r.empty) / r.seconds : 0.0, out.c_str());
  logInfo(line);
}

// ---- submaps -------------------------------------------------------------------------------------------------

int submaps(int argc, char** argv) {
  std::string output, layout = "sequence", run, regions_file, tiles;
  std::vector<std::string> args;
  std::vector<std::string> regions, maps;
  ds::LayoutOptions lo;
  ds::GroundSampling g;
  ds::AerialGrid a;
  ProcessingOptions proc;
  double tile_size = 100.0;
  bool resume = false, quiet = false;
  int threads = 0;
  std::size_t batch = 0;
  po::options_description opts(
      "Usage: pcl_hfl_dataset submaps ground SEQUENCE_DIR --output DIR [options]\n"
      "       pcl_hfl_dataset submaps aerial (--tiles tiles.csv | --map MAP.pcd...) --output DIR [options]\n"
      "Ground: one submap per sample (--rate Hz, --every-metres M or --every-frame), aggregating the scans of\n"
      "--window seconds (or --window-frames K on each side) in the sample frame's coordinates. Aerial: a grid of\n"
      "centres every --spacing m inside the regions (default: the map's extent), map axes. Then the pipeline below.\n"
      "Writes DIR/clouds/*.pcd and DIR/submaps.csv (a manifest: file,x,y,z,run,split,time,qx,qy,qz,qw = each\n"
      "submap's pose map_T_submap). Streams scans and tiles; --resume keeps finished submaps.\n"
      "Examples:\n"
      "  pcl_hfl_dataset submaps ground ../shared/data/mulran_riverside02_part1 --poses optimized_poses.txt \\\n"
      "      --every-frame --window-frames 2 --output riverside_submaps\n"
      "  pcl_hfl_dataset submaps aerial --tiles world/aerial/tiles.csv --region box,0,0,500,500 --output aerial\n"
      "Options");
  opts.add_options()("help,h", "this help")
      ("args", po::value(&args)->multitoken(), "ground SEQUENCE_DIR | aerial (positional)")
      ("output,o", po::value(&output), "output folder")
      ("layout", po::value(&layout)->default_value(layout), "sequence layout (ground): sequence, kitti, wild-places, pointnetvlad")
      ("rate", po::value(&g.rate_hz)->default_value(g.rate_hz), "ground samples per second of sequence time")
      ("every-metres", po::value(&g.every_metres)->default_value(0.0), "or one ground sample per M m of trajectory")
      ("every-frame", po::bool_switch(&g.every_frame), "or one ground sample per frame (keyframes)")
      ("window", po::value(&g.window)->default_value(g.window), "seconds of scans aggregated around a sample")
      ("window-frames", po::value(&g.window_frames)->default_value(-1), "or +-K frames around a sample")
      ("tiles", po::value(&tiles), "aerial map as tiles: tiles.csv (file,xmin,ymin,xmax,ymax[,ox,oy,oz])")
      ("map", po::value(&maps)->multitoken(), "aerial map as PCD files: streamed into DIR/tiles first")
      ("tile-size", po::value(&tile_size)->default_value(tile_size), "tile size (m) for --map")
      ("spacing", po::value(&a.spacing)->default_value(a.spacing), "aerial grid spacing (m)")
      ("region", po::value(&regions)->multitoken(), "aerial area: box,xmin,ymin,xmax,ymax | circle,x,y,r | polygon,x1,y1,...")
      ("regions", po::value(&regions_file), "file of regions, one per line")
      ("run", po::value(&run), "run name in the manifest (default: the sequence folder, or aerial)")
      ("resume", po::bool_switch(&resume), "keep submaps whose cloud exists and is valid")
      ("threads", po::value(&threads)->default_value(0), "threads (0: $OMP_NUM_THREADS or all cores)")
      ("batch", po::value(&batch)->default_value(0), "submaps per parallel batch (0: 4 per thread)")
      ("quiet,q", po::bool_switch(&quiet), "no progress");
  opts.add(processingDescription(proc)).add(layoutDescription(lo));
  po::variables_map vm;
  if (!parseCommandLine(argc, argv, opts, vm, "args")) return kExitOk;
  const auto pos = positionals(args, {"KIND", "SEQUENCE_DIR"}, 1);
  const std::string &kind = pos[0], &input = pos[1];
  if (output.empty()) throw po::error("--output DIR is required");
  setThreads(threads);
  proc.p.remove_ground = !proc.keep_ground;
  proc.p.csf = csfParams(proc.csf);
  ds::SubmapGenerator::Options config;
  config.processing = proc.p;
  config.output_dir = output;
  config.run = run;
  config.resume = resume;
  config.batch = batch;
  ds::SubmapGenerator generator(config);
  generator.setProgressCallback(progressReporter(quiet));
  ds::SubmapReport report;
  if (kind == "ground") {
    if (input.empty()) throw po::error("submaps ground needs the sequence folder");
    if (!tiles.empty() || !maps.empty() || !regions.empty()) throw po::error("--tiles, --map and --region are for aerial submaps");
    report = generator.generateGround(ds::readSequence(input, ds::parseSequenceLayout(layout), lo), g);
  } else if (kind == "aerial") {
    if (!input.empty()) throw po::error("submaps aerial takes no positional input: use --tiles or --map");
    if (tiles.empty() == maps.empty()) throw po::error("submaps aerial needs exactly one of --tiles and --map");
    a.regions = collectRegions(regions, regions_file);
    ds::TiledMap map;
    const std::string tile_dir = (fs::path(output) / "tiles").string();
    if (!tiles.empty()) {
      map = ds::TiledMap::readTilesCsv(tiles);
    } else if (resume && fs::exists(fs::path(tile_dir) / "tiles.csv")) {
      map = ds::TiledMap::readTilesCsv((fs::path(tile_dir) / "tiles.csv").string());
    } else {
      if (!quiet) logInfo(std::string(kTool) + ": streaming the map into tiles of " + std::to_string(tile_size) + " m");
      map = ds::retileMap(maps, tile_dir, tile_size);
    }
    report = generator.generateAerial(map, a);
  } else {
    throw po::error("submaps needs 'ground' or 'aerial'");
  }
  if (!quiet) reportSubmaps(report, output);
  return kExitOk;
}

// ---- ground / voxel ------------------------------------------------------------------------------------------

/** Runs \p filter on every input PCD and writes the result to OUTPUT_DIR/<name>; exit 3 when some failed. Clouds
 *  run in parallel, one per thread (the filter itself stays serial, so results do not depend on the thread count:
 *  CSF's spring sweep must stay serial to give the reference labels). Errors are reported in input order. */
int perCloud(const std::vector<std::string>& inputs, const std::string& out_dir,
             const std::function<pcl_hfl::PointMatrix(const pcl_hfl::PointMatrix&)>& filter) {
  if (inputs.empty()) throw po::error("no input cloud");
  if (out_dir.empty()) throw po::error("--output-dir DIR is required");
  makeDirectory(out_dir);
  std::vector<std::string> errors(inputs.size());
  const long n = static_cast<long>(inputs.size());
#pragma omp parallel for schedule(dynamic, 1) num_threads(pcl_hfl::getNumThreads())
  for (long i = 0; i < n; ++i) {
    const std::string& in = inputs[static_cast<std::size_t>(i)];
    try {
      const pcl_hfl::io::LoadedCloud c = pcl_hfl::io::loadPointsPCD(in);
      if (!c.origin.isZero()) throw pcl_hfl::InvalidInputError("'" + in + "' has UTM-sized coordinates: re-centre it first");
      pcl_hfl::io::writePointsPCD((fs::path(out_dir) / fs::path(in).filename()).string(), filter(c.points));
    } catch (const std::exception& e) {  // nothing may leave an OpenMP region
      errors[static_cast<std::size_t>(i)] = e.what();
    }
  }
  std::size_t failed = 0;
  for (const auto& e : errors)
    if (!e.empty()) {
      std::cerr << kTool << ": error: " << e << "\n";
      ++failed;
    }
  logInfo(std::string(kTool) + ": " + std::to_string(inputs.size() - failed) + " of " + std::to_string(inputs.size()) +
          " clouds written to " + out_dir);
  return failed == 0 ? kExitOk : failed == inputs.size() ? kExitFailed : kExitPartial;
}

// The submap pipeline without crop or counts: what the ground and voxel commands apply to whole clouds.
ds::SubmapProcessing wholeCloud() {
  ds::SubmapProcessing p;
  p.radius = std::numeric_limits<double>::infinity();
  p.remove_ground = false;
  p.min_points = 0;
  p.voxel_size = 0.0;
  return p;
}

int runPipeline(const std::vector<std::string>& inputs, const std::string& out_dir, const ds::SubmapProcessing& p) {
  return perCloud(inputs, out_dir, [&](const pcl_hfl::PointMatrix& points) {
    ds::SubmapStatus status;
    return ds::processSubmap(points, p, &status);
  });
}

// The inputs, output folder and threads of `ground` and `voxel`: clouds in, clouds of the same names out.
struct CloudBatchOptions {
  std::vector<std::string> inputs;
  std::string list, out_dir;
  int threads = 0;
};

po::options_description cloudBatchDescription(CloudBatchOptions& o) {
  po::options_description d("Inputs and output");
  d.add_options()
      ("input", po::value(&o.inputs)->multitoken(), "clouds")
      ("list", po::value(&o.list), "file of cloud paths, one per line ('-' = stdin)")
      ("output-dir,o", po::value(&o.out_dir), "output folder")
      ("threads", po::value(&o.threads)->default_value(0), "clouds processed at once (0: $OMP_NUM_THREADS or all cores)");
  return d;
}

int runCloudBatch(const CloudBatchOptions& o, const ds::SubmapProcessing& p) {
  setThreads(o.threads);
  return runPipeline(collectInputs(o.inputs, o.list), o.out_dir, p);
}

int ground(int argc, char** argv) {
  CloudBatchOptions batch;
  CsfOptions csf;
  po::options_description opts(
      "Usage: pcl_hfl_dataset ground PCD... --output-dir DIR [options]\n"
      "Cloth Simulation Filter ground removal of each cloud (Z up); writes the off-ground points as binary\n"
      "x y z PCDs of the same names.\n"
      "Example: pcl_hfl_dataset ground scans/*.pcd --output-dir objects\n"
      "Options");
  opts.add_options()("help,h", "this help");
  opts.add(cloudBatchDescription(batch));
  opts.add(csfDescription(csf));
  po::variables_map vm;
  if (!parseCommandLine(argc, argv, opts, vm, "input")) return kExitOk;
  ds::SubmapProcessing p = wholeCloud();
  p.remove_ground = true;
  p.csf = csfParams(csf);
  return runCloudBatch(batch, p);
}

int voxel(int argc, char** argv) {
  CloudBatchOptions batch;
  double leaf = 0.8;
  bool normalize = false;
  po::options_description opts(
      "Usage: pcl_hfl_dataset voxel PCD... --output-dir DIR [--leaf 0.8] [--pnv-normalize]\n"
      "Open3D voxel_down_sample (grid from the minimum minus half a leaf, voxel means) of each cloud, then\n"
      "optionally the PointNetVLAD normalization (mean centroid, 0.5 / mean distance, |p| <= 1).\n"
      "Example: pcl_hfl_dataset voxel submaps/*.pcd --leaf 0.8 --output-dir voxels\n"
      "Options");
  opts.add_options()("help,h", "this help")
      ("leaf", po::value(&leaf)->default_value(leaf), "voxel size (m); 0 = none")
      ("pnv-normalize", po::bool_switch(&normalize), "PointNetVLAD normalization after the voxels");
  opts.add(cloudBatchDescription(batch));
  po::variables_map vm;
  if (!parseCommandLine(argc, argv, opts, vm, "input")) return kExitOk;
  if (leaf < 0) throw po::error("--leaf must be >= 0");
  ds::SubmapProcessing p = wholeCloud();
  p.voxel_size = leaf;
  p.pointnetvlad_normalize = normalize;
  return runCloudBatch(batch, p);
}

// ---- import ----------------------------------------------------------------------------------------------------

namespace bags = pcl_hfl::bags;

void printTopics(const std::string& bag_path) {
  const auto bag = bags::openBag(bag_path);
  for (const auto& t : bag->getTopics()) std::cout << t.name << "\t" << t.type << "\t" << t.messages << "\n";
}

int importRosbag(int argc, char** argv) {
  std::string convert, manifest, tf_frames, run;
  std::vector<std::string> args;
  bags::BagImportOptions p;
  bool identity = false, list_topics = false, quiet = false;
  po::options_description opts(std::string(
      "Usage: pcl_hfl_dataset import rosbag BAG --cloud-topic TOPIC\n"
      "           (--odom-topic TOPIC | --tf-frames WORLD[,SENSOR] | --identity-poses) --convert OUT_DIR [options]\n"
      "       pcl_hfl_dataset import rosbag BAG --list-topics\n"
      "Reads the sensor_msgs/PointCloud2 clouds of a recording (ROS 1 .bag; ROS 2 .db3 or its folder; .mcap is not\n"
      "read: `ros2 bag convert` it to sqlite3) and writes the sequence layout the other commands read:\n"
      "OUT_DIR/scans/NNNNNN.pcd (x y z, and intensity, t (s after the stamp), label (ring) where the cloud has them;\n"
      "NaN points dropped), poses.txt (KITTI map_T_sensor), times.txt (header stamps, s).\n"
      "A cloud's pose is taken at its header stamp, interpolated between the two nearest poses:\n"
      "  --odom-topic: nav_msgs/Odometry (composed with /tf_static from its child frame to the cloud frame);\n"
      "  --tf-frames:  the /tf + /tf_static chain WORLD -> SENSOR (SENSOR: the cloud's frame_id by default);\n"
      "  neither: refused, unless --identity-poses puts every cloud at the origin.\n"
      "Clouds without a pose within reach (--max-pose-gap, --pose-tolerance) are skipped and counted.\n"
      "ROS 1 bags: ") + (bags::canReadRos1Bags() ? "read (rosbag_storage)" : "NOT read: built without rosbag_storage") +
      "\nExample: pcl_hfl_dataset import rosbag drive.bag --cloud-topic /velodyne_points --tf-frames map \\\n"
      "           --min-motion 1 --convert drive_seq\nOptions");
  opts.add_options()("help,h", "this help")
      ("args", po::value(&args)->multitoken(), "rosbag BAG (positional)")
      ("cloud-topic", po::value(&p.cloud_topic), "sensor_msgs/PointCloud2 topic")
      ("odom-topic", po::value(&p.odometry_topic), "nav_msgs/Odometry topic of the poses")
      ("tf-frames", po::value(&tf_frames), "WORLD[,SENSOR]: poses from the /tf tree")
      ("identity-poses", po::bool_switch(&identity), "no pose source: every pose the identity")
      ("tf-topic", po::value(&p.tf_topic)->default_value(p.tf_topic), "tf2_msgs/TFMessage topic")
      ("tf-static-topic", po::value(&p.tf_static_topic)->default_value(p.tf_static_topic), "static transforms")
      ("start", po::value(&p.start)->default_value(p.start), "first header stamp kept, s after the bag's start")
      ("end", po::value(&p.end), "last header stamp kept, s after the bag's start (default: the end)")
      ("every", po::value(&p.every)->default_value(p.every), "keep every K-th cloud of the range")
      ("min-motion", po::value(&p.min_motion)->default_value(p.min_motion),
       "keep a cloud only this far (m) from the last kept one")
      ("max-pose-gap", po::value(&p.lookup.max_gap)->default_value(p.lookup.max_gap),
       "interpolate between poses at most this far apart (s)")
      ("pose-tolerance", po::value(&p.lookup.tolerance)->default_value(p.lookup.tolerance),
       "else take the nearest pose within this (s)")
      ("convert", po::value(&convert), "output sequence folder")
      ("manifest", po::value(&manifest), "also write the manifest of the written sequence")
      ("run", po::value(&run), "run name of the manifest (default: the output folder's name)")
      ("list-topics", po::bool_switch(&list_topics), "print the bag's topics (name, type, messages) and stop")
      ("quiet,q", po::bool_switch(&quiet), "no progress");
  po::variables_map vm;
  if (!parseCommandLine(argc, argv, opts, vm, "args")) return kExitOk;
  const std::string bag = positionals(args, {"rosbag", "BAG"}, 2)[1];
  if (list_topics) {
    printTopics(bag);
    return kExitOk;
  }
  if (p.cloud_topic.empty()) throw po::error("import rosbag needs --cloud-topic (--list-topics shows them)");
  if (convert.empty()) throw po::error("import rosbag needs --convert OUT_DIR");
  const int sources = !p.odometry_topic.empty() + !tf_frames.empty() + identity;
  if (sources != 1)
    throw po::error("give one pose source: --odom-topic, --tf-frames or (to put every cloud at the origin) --identity-poses");
  if (!tf_frames.empty()) {
    const auto frames = splitList(tf_frames);
    if (frames.empty() || frames.size() > 2) throw po::error("--tf-frames takes WORLD or WORLD,SENSOR");
    p.pose_source = bags::PoseSource::kTransforms;
    p.world_frame = frames[0];
    if (frames.size() == 2) p.sensor_frame = frames[1];
  } else if (identity) {
    p.pose_source = bags::PoseSource::kIdentity;
  }
  const auto report = bags::importBag(bag, convert, p, progressReporter(quiet));
  for (const auto& note : report.notes) logInfo(std::string(kTool) + ": note: " + note);
  if (!manifest.empty()) ds::readSequence(convert, ds::SequenceLayout::kSequence, {}, run).toManifest().writeCsv(manifest);
  logInfo(std::string(kTool) + ": " + std::to_string(report.written) + " clouds written to " + convert + " (" +
          std::to_string(report.clouds_on_topic) + " read, " + std::to_string(report.clouds_in_range) + " in range; skipped: " +
          std::to_string(report.skipped_every) + " by --every, " + std::to_string(report.skipped_no_pose) + " without a pose, " +
          std::to_string(report.skipped_motion) + " by --min-motion; " + std::to_string(report.points_written) +
          " points, " + std::to_string(report.points_non_finite) + " NaN points dropped)");
  return kExitOk;
}

int importLayout(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]) == "rosbag") return importRosbag(argc, argv);
  std::string manifest, convert, to = "sequence", run;
  std::vector<std::string> args;
  ds::LayoutOptions lo;
  po::options_description opts(
      "Usage: pcl_hfl_dataset import LAYOUT DIR (--manifest OUT.csv | --convert OUT_DIR [--to LAYOUT])\n"
      "       (ROS recordings: pcl_hfl_dataset import rosbag BAG ..., see import rosbag -h)\n"
      "Reads a public layout: sequence | mulran (scans/ + KITTI poses + times.txt), kitti (velodyne/*.bin +\n"
      "poses.txt [+ calib.txt] + times.txt), wild-places (Clouds/ + poses*.csv), cs-wild-places (a forest\n"
      "folder of wild-places runs), pointnetvlad (<run>/pointcloud_20m_10overlap/*.bin + locations CSV).\n"
      "Writes a manifest of its clouds (file,x,y,z,run,split,time,qx,qy,qz,qw) and/or converts the clouds and\n"
      "poses into another layout (cs-wild-places: one run folder each).\n"
      "Example: pcl_hfl_dataset import mulran ../shared/data/mulran_riverside02_part1 --poses optimized_poses.txt \\\n"
      "           --manifest riverside.csv\n"
      "Options");
  opts.add_options()("help,h", "this help")
      ("args", po::value(&args)->multitoken(), "LAYOUT DIR (positional)")
      ("manifest", po::value(&manifest), "write the manifest of the clouds")
      ("convert", po::value(&convert), "write the sequence(s) in --to layout under this folder")
      ("to", po::value(&to)->default_value(to), "layout of --convert")
      ("run", po::value(&run), "run name (default: the folder name)");
  opts.add(layoutDescription(lo));
  po::variables_map vm;
  if (!parseCommandLine(argc, argv, opts, vm, "args")) return kExitOk;
  const auto pos = positionals(args, {"LAYOUT", "DIR"}, 2);
  const std::string &layout = pos[0], &dir = pos[1];
  if (manifest.empty() && convert.empty()) throw po::error("import needs --manifest and/or --convert");
  std::vector<ds::Sequence> sequences;
  if (layout == "cs-wild-places")
    sequences = ds::readForest(dir, lo);
  else
    sequences.push_back(ds::readSequence(dir, ds::parseSequenceLayout(layout), lo, run));
  ds::DatasetManifest all;
  std::size_t frames = 0;
  for (const auto& s : sequences) {
    for (auto& e : s.toManifest().entries) all.entries.push_back(std::move(e));
    frames += s.size();
    if (convert.empty()) continue;
    const ds::SequenceLayout out_layout = ds::parseSequenceLayout(to);
    const std::string out_dir = sequences.size() > 1 ? (fs::path(convert) / s.name).string() : convert;
    ds::SequenceWriter writer(out_dir, out_layout);
    for (std::size_t i = 0; i < s.size(); ++i) {
      const pcl_hfl::io::LoadedCloud c = s.loadFrame(i);
      // A re-centred cloud goes back to its own frame by its offset (exactly representable after rounding).
      writer.add(c.points, s.frames[i].pose * Eigen::Translation3d(c.origin), s.frames[i].time);
    }
    writer.finish();
  }
  if (!manifest.empty()) all.writeCsv(manifest);
  logInfo(std::string(kTool) + ": " + std::to_string(frames) + " clouds in " + std::to_string(sequences.size()) +
          " run(s)" + (manifest.empty() ? "" : ", manifest " + manifest) + (convert.empty() ? "" : ", converted to " + convert));
  return kExitOk;
}

// ---- split -----------------------------------------------------------------------------------------------------

int split(int argc, char** argv) {
  std::vector<std::string> manifests, tests, vals;
  std::string regions_file, val_file, out_dir, database_runs, query_runs;
  ds::SplitOptions o;
  bool whole_runs = false, train_only = false;
  po::options_description opts(
      "Usage: pcl_hfl_dataset split MANIFEST... --test-region R... [--val-region R...] --output-dir DIR\n"
      "Splits submaps by regions (map coordinates) as the Wild-Places/CS-Wild-Places generators do: queries are\n"
      "the clouds of the query runs inside a test region; the database is the clouds of the database runs inside\n"
      "a test region (--database-whole-runs: all of them, as CS-Wild-Places uses every aerial submap); training\n"
      "clouds are those whose --buffer disc meets no test or validation region; validation clouds lie inside a\n"
      "validation region. Writes DIR/train.csv (split train/val), DIR/database.csv, DIR/queries.csv.\n"
      "Regions: box,xmin,ymin,xmax,ymax | circle,x,y,r | polygon,x1,y1,x2,y2,x3,y3,...\n"
      "Example: pcl_hfl_dataset split ground/submaps.csv aerial/submaps.csv --database-runs aerial \\\n"
      "           --database-whole-runs --test-region box,100,-50,400,250 --output-dir split\n"
      "Options");
  opts.add_options()("help,h", "this help")
      ("manifest", po::value(&manifests)->multitoken(), "submap manifests (pcl_hfl_dataset submaps / import)")
      ("test-region", po::value(&tests)->multitoken(), "a test region")
      ("test-regions", po::value(&regions_file), "file of test regions, one per line")
      ("val-region", po::value(&vals)->multitoken(), "a validation region")
      ("val-regions", po::value(&val_file), "file of validation regions")
      ("buffer", po::value(&o.buffer)->default_value(o.buffer), "training clouds this close to a region are left out (m)")
      ("database-runs", po::value(&database_runs), "comma-separated runs forming the database (default: all)")
      ("query-runs", po::value(&query_runs), "comma-separated runs giving queries (default: the others)")
      ("database-whole-runs", po::bool_switch(&whole_runs), "every cloud of the database runs, not only in test regions")
      ("train-only", po::bool_switch(&train_only),
       "write train.csv only (training clouds of data whose test sets are made elsewhere: the runs need not meet "
       "the test regions)")
      ("output-dir,o", po::value(&out_dir), "output folder");
  po::variables_map vm;
  if (!parseCommandLine(argc, argv, opts, vm, "manifest")) return kExitOk;
  if (manifests.empty()) throw po::error("split needs at least one manifest");
  if (out_dir.empty()) throw po::error("--output-dir DIR is required");
  o.test_regions = collectRegions(tests, regions_file);
  o.val_regions = collectRegions(vals, val_file);
  if (o.test_regions.empty()) throw po::error("split needs a test region");
  o.database_runs = splitList(database_runs);
  o.query_runs = splitList(query_runs);
  o.database_inside_regions = !whole_runs;
  const ds::DatasetSplit s = ds::splitByRegions(readManifests(manifests).entries, o);
  makeDirectory(out_dir);
  ds::DatasetManifest train{s.train};
  train.entries.insert(train.entries.end(), s.val.begin(), s.val.end());
  std::vector<std::pair<const char*, const std::vector<ds::ManifestEntry>*>> outputs = {{"train.csv", &train.entries}};
  if (!train_only) outputs.insert(outputs.end(), {{"database.csv", &s.database}, {"queries.csv", &s.queries}});
  for (const auto& [name, entries] : outputs)  // all checked before any is written
    if (entries->empty()) throw pcl_hfl::InvalidInputError(std::string("the split leaves ") + name + " empty");
  for (const auto& [name, entries] : outputs) ds::DatasetManifest{*entries}.writeCsv((fs::path(out_dir) / name).string());
  logInfo(std::string(kTool) + ": " + std::to_string(s.train.size()) + " train, " + std::to_string(s.val.size()) +
          " val, " + std::to_string(s.excluded) + " left out near the regions; " + std::to_string(s.database.size()) +
          " database, " + std::to_string(s.queries.size()) + " queries -> " + out_dir);
  return kExitOk;
}

// ---- pickles ---------------------------------------------------------------------------------------------------

int pickles(int argc, char** argv) {
  std::string train, database, queries, root, out_dir, prefix = "pcl_hfl", from, to_manifest;
  ds::TupleOptions t;
  double threshold = 30.0;
  po::options_description opts(
      "Usage: pcl_hfl_dataset pickles [--train train.csv] [--database db.csv --queries q.csv] --dataset-root ROOT\n"
      "           --output-dir DIR [--prefix NAME]\n"
      "       pcl_hfl_dataset pickles --from FILE.pickle --dataset-root ROOT --manifest OUT.csv\n"
      "Writes the official HOTFormerLoc pickles: NAME_training_queries.pickle from the 'train' entries (and\n"
      "NAME_validation_queries.pickle from the 'val' ones): {id: TrainingTuple} with positives closer than\n"
      "--pos-dist and non-negatives closer than --neg-dist; NAME_evaluation_database.pickle and\n"
      "NAME_evaluation_query.pickle: one set per run, query elements with their true neighbours (within\n"
      "--eval-threshold) in every other set. Paths inside are relative to --dataset-root. --from reads an\n"
      "official pickle (training or evaluation) into a manifest.\n"
      "Example: pcl_hfl_dataset pickles --train split/train.csv --database split/database.csv \\\n"
      "           --queries split/queries.csv --dataset-root . --prefix forest --output-dir pickles\n"
      "Options");
  opts.add_options()("help,h", "this help")
      ("train", po::value(&train), "manifest with train (and val) entries")
      ("database", po::value(&database), "manifest of the database clouds")
      ("queries", po::value(&queries), "manifest of the query clouds")
      ("dataset-root", po::value(&root), "folder the pickle paths are relative to")
      ("output-dir,o", po::value(&out_dir), "output folder")
      ("prefix", po::value(&prefix)->default_value(prefix), "file name prefix (e.g. the location)")
      ("pos-dist", po::value(&t.positive_distance)->default_value(t.positive_distance), "positives closer than (m)")
      ("neg-dist", po::value(&t.negative_distance)->default_value(t.negative_distance), "non-negatives closer than (m)")
      ("eval-threshold", po::value(&threshold)->default_value(threshold), "true neighbours within (m; CS-WP 30)")
      ("from", po::value(&from), "read this official pickle")
      ("manifest", po::value(&to_manifest), "manifest written from --from");
  po::variables_map vm;
  if (!parseCommandLine(argc, argv, opts, vm)) return kExitOk;
  if (root.empty()) throw po::error("--dataset-root is required");
  if (!from.empty()) {
    if (to_manifest.empty()) throw po::error("--from needs --manifest OUT.csv");
    ds::DatasetManifest m;
    std::string what;
    try {
      m = ds::manifestFromTrainingPickle(ds::readTrainingPickle(from), root, "train", nullptr);
      what = "training tuples";
    } catch (const pcl_hfl::FormatError&) {
      const auto sets = ds::readEvaluationPickle(from);  // not a training pickle: an evaluation one, or an error
      m = ds::manifestFromEvaluationPickle(sets, root, "test");
      what = "evaluation elements in " + std::to_string(sets.size()) + " sets";
    }
    m.writeCsv(to_manifest);
    logInfo(std::string(kTool) + ": " + std::to_string(m.entries.size()) + " " + what + " -> " + to_manifest);
    return kExitOk;
  }
  if (out_dir.empty()) throw po::error("--output-dir DIR is required");
  if (train.empty() && database.empty()) throw po::error("give --train and/or --database with --queries");
  if (database.empty() != queries.empty()) throw po::error("--database and --queries go together");
  makeDirectory(out_dir);
  const auto file = [&](const std::string& name) { return (fs::path(out_dir) / (prefix + "_" + name)).string(); };
  if (!train.empty()) {
    const auto m = readManifests({train});
    for (const char* split : {"train", "val"}) {
      const auto entries = m.split(split);
      if (entries.empty()) continue;
      const std::string name = std::string(split == std::string("train") ? "training" : "validation") + "_queries.pickle";
      ds::writeTrainingPickle(file(name), ds::trainingPickleFromManifest(entries, ds::buildTuples(entries, t), root));
      logInfo(std::string(kTool) + ": " + std::to_string(entries.size()) + " tuples -> " + file(name));
    }
  }
  if (!database.empty()) {
    std::vector<ds::EvaluationSet> db_sets, q_sets;
    ds::evaluationPicklesFromManifest(readManifests({database}).entries, readManifests({queries}).entries, threshold,
                                      root, &db_sets, &q_sets);
    ds::writeEvaluationPickle(file("evaluation_database.pickle"), db_sets);
    ds::writeEvaluationPickle(file("evaluation_query.pickle"), q_sets);
    logInfo(std::string(kTool) + ": " + std::to_string(db_sets.size()) + " sets -> " + file("evaluation_{database,query}.pickle"));
  }
  return kExitOk;
}

int run(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "-h" || std::string(argv[1]) == "--help") {
    std::cout << kUsage << "\n";
    return argc < 2 ? kExitUsage : kExitOk;
  }
  const std::string command = argv[1];
  static const std::map<std::string, int (*)(int, char**)> commands = {
      {"submaps", submaps}, {"ground", ground}, {"voxel", voxel}, {"import", importLayout},
      {"split", split},     {"pickles", pickles}};
  const auto it = commands.find(command);
  if (it == commands.end()) throw po::error("unknown command '" + command + "'");
  return it->second(argc - 1, argv + 1);
}

}  // namespace

int main(int argc, char** argv) {
  return runTool(kTool, [&] { return run(argc, argv); });
}
