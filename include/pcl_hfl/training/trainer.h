// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file trainer.h Training HOTFormerLoc with the official recipe (spec §5): batch sampler, augmentations,
 *  multistaged backpropagation of TruncatedSmoothAP (+ optional MESA), Adam with warm-up and milestones,
 *  validation with the evaluation library, official-layout `.ckpt` checkpoints, a per-epoch CSV log.
 *  LibTorch stays behind the pimpl; the device is chosen at run time ("cpu", "cuda", "cuda:N", "auto").
 *
 * Output directory: `latest.ckpt` (every epoch), `best.ckpt` (best validation AR@1), `e<N>.ckpt` (every
 * save_every epochs), `final.ckpt`, `training_log.csv`, `training_curves.png`.
 */
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <pcl_hfl/model/hotformerloc.h>
#include <pcl_hfl/model/model_config.h>
#include <pcl_hfl/training/augmentation.h>
#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/training/lr_schedule.h>
#include <pcl_hfl/training/training_report.h>

namespace pcl_hfl {
namespace training {

struct TrainerOptions {
  /** Network (its drop_path = stochastic depth, grad_checkpoint) + the [INFERENCE] settings. Its crop_radius > 0
   *  keeps only points within that horizontal distance of the sensor when a cloud is loaded (before augmentation),
   *  as the official CS-Wild-Places submaps are cut to 30 m (spec §7): raw 360° scans need it, their bounding box,
   *  which the normalization scales by, swings with a few far returns. Inference crops the same way. */
  ModelConfig model;
  std::string initial_weights;       ///< optional .pth/.ckpt to start from (fine-tuning); else seeded init
  std::string resume;                ///< a .ckpt written by this trainer (or the official one) to continue
  std::string output_dir;            ///< where checkpoints and logs go (created)
  std::string device = "cpu";        ///< cpu | cuda | cuda:N | auto
  std::uint64_t seed = 42;
  int epochs = 100;
  int batch_size = 2048;             ///< clouds per optimiser step (pairs = batch_size / 2)
  int batch_split_size = 128;        ///< clouds per sub-batch (one merged octree, one forward pass)
  LrSchedule schedule;
  double weight_decay = 1e-4;
  double tau = 0.01;
  int positives_per_query = 4;
  double mesa = 0.0;                 ///< weight of the MESA distillation term; 0 = off
  double mesa_start_ratio = 0.15;    ///< active when epoch / epochs > this
  double ema_decay = 0.9998;

  datasets::TupleOptions tuples;
  AugmentationOptions augmentation;  ///< `normalize` is taken from model.normalize_points

  int val_every = 5;                 ///< validate every N epochs (and before training, and at the end); 0 = never
  double eval_distance = 25.0;       ///< true positive radius of the validation (metres)
  bool val_rotate_queries = false;   ///< rotate validation queries by a random yaw (rotation invariance check)
  bool val_skip_same_run = false;    ///< database entries of the query's run are not candidates
  int val_batch_size = 1;            ///< clouds per validation forward pass
  int save_every = 10;
  /** Bytes of (cropped) clouds kept in memory between uses; clouds beyond it are read from disk at every use
   *  (each is read and checked once when the trainer starts either way). */
  std::size_t cloud_cache_bytes = std::size_t(2) << 30;
  /** Read, augment and build the octrees of the next batch on a second thread while the current one trains (the
   *  same results as serial loading; one more batch's contexts in memory). */
  bool overlap_loading = true;
  /** kBFloat16: the linear layers' and octree convolutions' products of the training's forward and backward passes
   *  in bf16 (HotFormerLocNetImpl::setProductPrecision; stage 1 on the inference network's bf16 products), the
   *  parameters, gradients, Adam and validation in float32. \throws ModelError on a CPU without AVX512_BF16
   *  (HotFormerLoc::requirePrecision). */
  Precision precision = Precision::kFloat32;
};

class Trainer {
 public:
  using Ptr = std::shared_ptr<Trainer>;

  /** \p train_tuples, when given, are the positives / non-negatives of the 'train' entries (in manifest order),
   *  e.g. from an official training pickle; otherwise they are built from the positions (options.tuples).
   *  \throws InvalidInputError (no training pairs, bad options, tuples of another size), ModelError, IOError
   *  (clouds, output dir). */
  Trainer(const TrainerOptions& options, const datasets::DatasetManifest& manifest,
          const datasets::TrainingTuples* train_tuples = nullptr);
  ~Trainer();
  Trainer(const Trainer&) = delete;
  Trainer& operator=(const Trainer&) = delete;

  /** Receives one-line progress messages (batch progress, epoch summaries). */
  void setProgressCallback(std::function<void(const std::string&)> callback);

  /** Trains from the current epoch (0, or the resumed one) to options.epochs. \return the records of this run. */
  std::vector<EpochRecord> train();
  /** One epoch; writes checkpoints and the log. */
  EpochRecord trainEpoch();
  /** Validation of the current model on the `val` split. \throws InvalidInputError if it is empty. */
  ValidationResult validate();

  int getEpoch() const;
  /** Clouds of the train and val splits, and how many of them are kept in memory (TrainerOptions::cloud_cache_bytes). */
  std::size_t numClouds() const;
  std::size_t numCachedClouds() const;
  /** Descriptors of prepared-from-raw clouds with the current weights, row-major B x D (eval mode). */
  std::vector<float> describe(const std::vector<PointMatrix>& raw_clouds);
  /** Writes a training checkpoint of the current state. */
  void saveCheckpoint(const std::string& path) const;

  /** Whether the LibTorch this library was built with can use a CUDA device now. */
  static bool cudaAvailable();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace training
}  // namespace pcl_hfl
