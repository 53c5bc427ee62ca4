// SPDX-License-Identifier: BSD-3-Clause
// pcl_hfl_train: train HOTFormerLoc on a manifest of clouds with the official recipe (docs/training.md).
#include <iostream>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

#include <pcl_hfl/datasets/official_pickles.h>
#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/model/hotformerloc.h>
#include <pcl_hfl/training/trainer.h>

#include "model_tool_options.h"

namespace po = boost::program_options;
using namespace pcl_hfl_tools;

namespace {

const char* kUsage =
    "Usage: pcl_hfl_train [options] --manifest FILE --output-dir DIR\n"
    "       pcl_hfl_train [options] --official-train T.pickle [--official-val V.pickle] --dataset-root ROOT\n"
    "           --output-dir DIR\n"
    "       pcl_hfl_train --make-manifest DATASET_DIR [--val-stretch 0.4:0.6] --output-manifest FILE\n"
    "       pcl_hfl_train --model-config CFG --average A.ckpt B.ckpt ... --output-weights OUT.pth\n"
    "Trains HOTFormerLoc with the official recipe: pair batches, augmentations, multistaged backpropagation of\n"
    "TruncatedSmoothAP (+ optional MESA), Adam with warm-up and milestones. Writes latest/best/final .ckpt files\n"
    "(official layout, loadable by the other pcl_hfl tools with --weights), training_log.csv and\n"
    "training_curves.png into DIR. Manifest format: docs/training.md. An official training pickle ({id:\n"
    "TrainingTuple}, docs/datasets.md) replaces the manifest: its clouds are ROOT/rel_scan_filepath and its\n"
    "positives and non-negatives are used as given (--pos-dist/--neg-dist then do not apply to training).\n"
    "Exit status: 0 done, 1 failure, 2 bad usage.\n"
    "Example:\n"
    "  pcl_hfl_train --make-manifest ../shared/data/mulran_riverside02_part1 --val-stretch 0.4:0.6 \\\n"
    "      --output-manifest riverside.csv\n"
    "  pcl_hfl_train --model-config share/training/compact.cfg --manifest riverside.csv --output-dir run1 \\\n"
    "      --epochs 120 --batch-size 32 --batch-split-size 8 --lr 1e-3 --warmup-epochs 5 --milestones 90 \\\n"
    "      --eval-dist 12 --val-every 5 --val-rotate-queries --seed 42\n"
    "  pcl_hfl_train --model-config share/training/compact.cfg --average run1/e100.ckpt run1/e110.ckpt \\\n"
    "      run1/e120.ckpt --output-weights run1/averaged.pth   (the mean of one run's last checkpoints)\n"
    "Training";

std::vector<int> parseIntList(const std::string& s, const char* what) {
  std::vector<int> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      out.push_back(std::stoi(item));
    } catch (const std::exception&) {
      throw po::error(std::string("--") + what + ": '" + item + "' is not an integer");
    }
  }
  return out;
}

int makeManifest(const std::string& dir, const std::string& poses, const std::string& run, const std::string& stretch,
                 const std::string& out) {
  if (out.empty()) throw po::error("--make-manifest needs --output-manifest FILE");
  double b = 0.0, e = 0.0;
  if (!stretch.empty()) {
    const auto colon = stretch.find(':');
    if (colon == std::string::npos) throw po::error("--val-stretch wants BEGIN:END fractions, e.g. 0.4:0.6");
    try {
      b = std::stod(stretch.substr(0, colon));
      e = std::stod(stretch.substr(colon + 1));
    } catch (const std::exception&) {
      throw po::error("--val-stretch wants BEGIN:END fractions, e.g. 0.4:0.6");
    }
  }
  const auto m = pcl_hfl::datasets::manifestFromKittiPoses(dir, poses, run, b, e);
  m.writeCsv(out);
  logInfo("pcl_hfl_train: wrote " + std::to_string(m.entries.size()) + " entries (" +
          std::to_string(m.split("val").size()) + " val) to " + out);
  return kExitOk;
}

// Averaging the weights of one run's late checkpoints evens out their epoch-to-epoch noise (models/README.md
// measures it); the structure of --model-config checks that every file holds that network.
int averageWeights(const pcl_hfl::ModelSource& src, const std::vector<std::string>& inputs, const std::string& out) {
  if (out.empty()) throw po::error("--average needs --output-weights FILE");
  pcl_hfl::HotFormerLoc net(pcl_hfl::resolveModelConfig(src));
  net.loadAveragedWeights(inputs);
  net.saveWeights(out);
  logInfo("pcl_hfl_train: wrote the mean of " + std::to_string(inputs.size()) + " weights files to " + out);
  return kExitOk;
}

int run(int argc, char** argv) {
  ModelOptions model_opts;
  pcl_hfl::training::TrainerOptions t;
  std::string manifest_path, milestones = "50", make_manifest, poses = "optimized_poses.txt", run_name, stretch,
              out_manifest, official_train, official_val, dataset_root, output_weights;
  std::vector<std::string> average;
  bool quiet = false, serial_loading = false;
  long long cache_mib = static_cast<long long>(pcl_hfl::training::TrainerOptions().cloud_cache_bytes >> 20);
  po::options_description opts(kUsage);
  opts.add_options()("help,h", "this help")
      ("manifest", po::value(&manifest_path), "CSV manifest: file,x,y[,z][,run][,split] (docs/training.md)")
      ("official-train", po::value(&official_train), "official training pickle instead of a manifest")
      ("official-val", po::value(&official_val), "official pickle of the validation clouds (their tuples are unused)")
      ("dataset-root", po::value(&dataset_root), "folder the official pickles' paths are relative to")
      ("output-dir,o", po::value(&t.output_dir), "checkpoints, training_log.csv, training_curves.png")
      ("resume", po::value(&t.resume), "continue from a .ckpt (model, optimiser, schedule position, RNG, log)")
      ("device", po::value(&t.device)->default_value("cpu"), "cpu | cuda | cuda:N | auto")
      ("epochs", po::value(&t.epochs)->default_value(t.epochs), "training epochs")
      ("batch-size", po::value(&t.batch_size)->default_value(t.batch_size), "clouds per optimiser step (even)")
      ("batch-split-size", po::value(&t.batch_split_size)->default_value(t.batch_split_size),
       "clouds per sub-batch of the multistaged backpropagation (bounds memory)")
      ("lr", po::value(&t.schedule.base_lr)->default_value(t.schedule.base_lr), "Adam learning rate")
      ("weight-decay", po::value(&t.weight_decay)->default_value(t.weight_decay), "coupled L2 weight decay")
      ("warmup-epochs", po::value(&t.schedule.warmup_epochs)->default_value(t.schedule.warmup_epochs), "LR warm-up")
      ("milestones", po::value(&milestones)->default_value(milestones),
       "comma-separated epochs after the warm-up where the LR is multiplied by --gamma")
      ("gamma", po::value(&t.schedule.gamma)->default_value(t.schedule.gamma), "LR factor at each milestone")
      ("tau", po::value(&t.tau)->default_value(t.tau), "TruncatedSmoothAP temperature tau1")
      ("positives-per-query", po::value(&t.positives_per_query)->default_value(t.positives_per_query), "k")
      ("mesa", po::value(&t.mesa)->default_value(t.mesa), "MESA self-distillation weight (0 = off)")
      ("mesa-start-ratio", po::value(&t.mesa_start_ratio)->default_value(t.mesa_start_ratio),
       "MESA is active when epoch/epochs exceeds this")
      ("ema-decay", po::value(&t.ema_decay)->default_value(t.ema_decay), "EMA teacher decay")
      ("pos-dist", po::value(&t.tuples.positive_distance)->default_value(t.tuples.positive_distance),
       "positives closer than this (m)")
      ("neg-dist", po::value(&t.tuples.negative_distance)->default_value(t.tuples.negative_distance),
       "negatives at least this far (m)")
      ("skip-same-run", po::bool_switch(&t.tuples.skip_same_run), "positives only from other runs")
      ("aug-mode", po::value(&t.augmentation.mode)->default_value(t.augmentation.mode),
       "0 none, 1 without rotation, 2 with rotation")
      ("set-aug-mode", po::value(&t.augmentation.set_mode)->default_value(t.augmentation.set_mode),
       "0 none, 1 small rotation + flip, 2 flip")
      ("rot-deg", po::value(&t.augmentation.rotation_deg)->default_value(t.augmentation.rotation_deg),
       "max random yaw of aug-mode 2 (degrees)")
      ("val-every", po::value(&t.val_every)->default_value(t.val_every),
       "validate on the 'val' split every N epochs (0 = never)")
      ("eval-dist", po::value(&t.eval_distance)->default_value(t.eval_distance), "validation true-positive radius (m)")
      ("val-rotate-queries", po::bool_switch(&t.val_rotate_queries), "rotate validation queries by a random yaw")
      ("val-skip-same-run", po::bool_switch(&t.val_skip_same_run), "validation ignores same-run database entries")
      ("val-batch-size", po::value(&t.val_batch_size)->default_value(t.val_batch_size), "clouds per validation pass")
      ("save-every", po::value(&t.save_every)->default_value(t.save_every), "also keep e<N>.ckpt every N epochs")
      ("cloud-cache-mib", po::value(&cache_mib)->default_value(cache_mib),
       "MiB of clouds kept in memory; the rest are read from disk at every use")
      ("serial-loading", po::bool_switch(&serial_loading),
       "read and augment each batch when it is needed, not beside the previous step (same results)")
      ("quiet,q", po::bool_switch(&quiet), "only epoch summaries")
      ("make-manifest", po::value(&make_manifest), "write a manifest of a KITTI-pose dataset dir and exit")
      ("poses", po::value(&poses)->default_value(poses), "pose file inside the dataset dir (--make-manifest)")
      ("run", po::value(&run_name), "run name written to the manifest (--make-manifest)")
      ("val-stretch", po::value(&stretch), "BEGIN:END fractions of the drive marked 'val' (--make-manifest)")
      ("output-manifest", po::value(&out_manifest), "manifest file to write (--make-manifest)")
      ("average", po::value(&average)->multitoken(),
       "write the mean of these weights files (.ckpt/.pth of one network) to --output-weights and exit")
      ("output-weights", po::value(&output_weights), "the averaged weights, official .pth layout (--average)");
  opts.add(modelOptionsDescription(model_opts));
  po::variables_map vm;
  if (!parseCommandLine(argc, argv, opts, vm)) return kExitOk;
  if (!make_manifest.empty()) return makeManifest(make_manifest, poses, run_name, stretch, out_manifest);
  if (!average.empty()) {
    if (!model_opts.weights_path.empty()) throw po::error("--average takes the weights files; drop --weights");
    model_opts.random_weights = true;  // the network is built from the config alone, then overwritten
    return averageWeights(toModelSource(model_opts), average, output_weights);
  }
  if (!output_weights.empty()) throw po::error("--output-weights goes with --average");
  if (manifest_path.empty() == official_train.empty())
    throw po::error("give one of --manifest FILE and --official-train PICKLE");
  if (!official_val.empty() && official_train.empty()) throw po::error("--official-val goes with --official-train");
  if (t.output_dir.empty()) throw po::error("--output-dir DIR is required");
  t.initial_weights = model_opts.weights_path;
  // Without --weights the network starts from the official initialisation, seeded.
  if (t.initial_weights.empty()) model_opts.random_weights = true;
  const pcl_hfl::ModelSource src = toModelSource(model_opts);
  t.model = pcl_hfl::resolveModelConfig(src);  // a crop radius is what raw 360-degree scans need
  t.seed = src.seed;
  t.precision = src.precision;  // bf16: the training's products (TrainerOptions::precision)
  t.schedule.milestones = parseIntList(milestones, "milestones");
  if (cache_mib < 0) throw po::error("--cloud-cache-mib must be >= 0");
  t.cloud_cache_bytes = static_cast<std::size_t>(cache_mib) << 20;
  t.overlap_loading = !serial_loading;

  namespace ds = pcl_hfl::datasets;
  ds::DatasetManifest manifest;
  ds::TrainingTuples tuples;
  if (official_train.empty()) {
    manifest = ds::DatasetManifest::fromCsv(manifest_path);
  } else {
    manifest = ds::manifestFromTrainingPickle(ds::readTrainingPickle(official_train), dataset_root, "train", &tuples);
    if (!official_val.empty())
      for (auto& e : ds::manifestFromTrainingPickle(ds::readTrainingPickle(official_val), dataset_root, "val", nullptr).entries)
        manifest.entries.push_back(std::move(e));
  }
  pcl_hfl::training::Trainer trainer(t, manifest, official_train.empty() ? nullptr : &tuples);
  logInfo("pcl_hfl_train: " + std::to_string(trainer.numClouds()) + " clouds, " +
          std::to_string(trainer.numCachedClouds()) + " kept in memory (--cloud-cache-mib)");
  const bool tty = isatty(STDERR_FILENO);
  trainer.setProgressCallback([&](const std::string& line) {
    const bool batch_line = line.find(" batch ") != std::string::npos;
    if (batch_line && quiet) return;
    if (batch_line && tty)
      std::cerr << "\r" << line << "\033[K" << std::flush;
    else
      std::cerr << (tty ? "\r" : "") << line << (tty ? "\033[K\n" : "\n") << std::flush;
  });
  trainer.train();
  logInfo("pcl_hfl_train: finished; checkpoints and log in " + t.output_dir);
  return kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  return runTool("pcl_hfl_train", [&] { return run(argc, argv); });
}
