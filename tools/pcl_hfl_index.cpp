// SPDX-License-Identifier: BSD-3-Clause
// pcl_hfl_index: build, grow and inspect a descriptor index (.hfli) from .desc files.
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include <boost/program_options.hpp>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>
#include <pcl_hfl/io/descriptor_file.h>
#include <pcl_hfl/retrieval/descriptor_index.h>
#include <pcl_hfl/datasets/map_poses.h>
#include <pcl_hfl/retrieval/positions.h>

#include "tool_common.h"

namespace po = boost::program_options;
using namespace pcl_hfl;

namespace {

int run(int argc, char** argv) {
  std::string output, base, positions, pose_format = "auto", info, assume_model;
  std::vector<std::string> inputs;
  bool merge = false;
  pcl_hfl_tools::IndexOptions index_opts;
  po::options_description opts(
      "Usage: pcl_hfl_index [options] -o MAP.hfli DESC...\n"
      "Builds an index from .desc files (binary or pcl_hfl PCD), or grows an existing one with --base.\n"
      "Positions, or full poses for localization (pcl_hfl_query --verify prints world_T_query), come from a\n"
      "positions CSV (name,x,y[,z][,qx,qy,qz,qw]), a dataset manifest, a KITTI pose file (line i: the entry whose\n"
      "file stem is i, e.g. scans/000012.pcd) or a TUM trajectory (the entry whose stem is the time).\n"
      "Example: pcl_hfl_index -o map.hfli --positions poses.csv --mode int8 run1.desc run2.desc\n"
      "         pcl_hfl_index -o map.hfli --positions run1/poses.txt run1.desc   (KITTI poses of run1/scans)\n"
      "         pcl_hfl_index --base map.hfli -o map.hfli run3.desc   (append)\n"
      "         pcl_hfl_index -o map.hfli --faiss ivfpq --train-sample 200000 run*.desc   (FAISS IVF-PQ)\n"
      "         pcl_hfl_index --merge -o map.hfli shard-1.hfli shard-2.hfli   (shards of one map, in order)\n"
      "         pcl_hfl_index --info map.hfli\n"
      "Options");
  opts.add_options()
      ("help,h", "print this help")
      ("output,o", po::value(&output), "index file to write (atomic; may equal --base)")
      ("base", po::value(&base), "existing index to append the inputs to")
      ("positions", po::value(&positions), "positions or poses attached to matching names (formats above)")
      ("pose-format", po::value(&pose_format)->default_value(pose_format),
       "--positions file: auto | positions | manifest | kitti | tum")
      ("info", po::value(&info), "print a summary of an index and exit")
      ("merge", po::bool_switch(&merge),
       "the inputs are indexes (.hfli) to concatenate in the order given, rows, names and positions; the mode is the "
       "first's unless given, its structure built over the merged map")
      ("inputs", po::value(&inputs)->multitoken(), ".desc files");
  opts.add(pcl_hfl_tools::indexOptionsDescription(index_opts, true));
  opts.add(pcl_hfl_tools::descriptorInputOptions(assume_model));
  po::variables_map vm;
  if (!pcl_hfl_tools::parseCommandLine(argc, argv, opts, vm, "inputs")) return pcl_hfl_tools::kExitOk;
  if (!info.empty()) {
    const auto index = retrieval::DescriptorIndex::load(info);
    std::size_t with_pos = 0;
    std::size_t with_pose = 0;
    for (std::size_t i = 0; i < index.size(); ++i) {
      const auto p = index.getPosition(i);
      with_pos += p.has_value();
      with_pose += p && p->has_orientation;
    }
    const auto& p = index.getParams();
    std::cout << "descriptors\t" << index.size() << "\ndimension\t" << index.getDescriptorSize() << "\nmodel\t"
              << index.getModel().toString() << "\nmode\t" << retrieval::toString(p.mode) << "\npositions\t"
              << with_pos << "\nposes\t" << with_pose << "\ntrees\t" << p.kdtree_trees << "\nbranching\t" << p.kmeans_branching
              << "\niterations\t" << p.kmeans_iterations << "\nchecks\t" << p.checks << "\nrerank\t" << p.rerank
              << "\n";
    if (p.mode == retrieval::SearchMode::kFaiss)
      std::cout << "faiss\t" << p.faiss << "\nnprobe\t" << p.nprobe << "\nef_search\t" << p.ef_search
                << "\ntrain_sample\t" << p.train_sample << "\non_disk\t" << (p.on_disk ? "yes" : "no")
                << "\nstructure\t" << index.describeSearchStructure() << "\nmemory_bytes\t" << index.memoryBytes()
                << "\n";
    return pcl_hfl_tools::kExitOk;
  }
  if (output.empty()) throw po::error("--output is required");
  std::optional<datasets::PoseFileFormat> format;
  if (pose_format != "auto") try {
      format = datasets::parsePoseFileFormat(pose_format);
    } catch (const InvalidInputError& e) {
      throw po::error(std::string("--pose-format: ") + e.what());
    }
  if (inputs.empty() && base.empty()) throw po::error("no input .desc files");
  if (merge && !base.empty()) throw po::error("--merge takes the indexes as inputs, not --base");
  std::vector<std::string> read_only = inputs;  // the base is replaced only when it is the output
  if (!positions.empty()) read_only.push_back(positions);
  pcl_hfl_tools::refuseOutputOverInput({output}, read_only);

  // Appends to one index are serialised: each reads the index the previous one wrote (none is lost).
  std::optional<io::FileUpdateLock> lock;
  if (std::filesystem::exists(output)) lock.emplace(output);
  retrieval::DescriptorIndex index = base.empty() ? retrieval::DescriptorIndex() : retrieval::DescriptorIndex::load(base);
  const retrieval::IndexParams params = pcl_hfl_tools::applyIndexOptions(index_opts, index.getParams());
  index.setParams(params);
  const auto read_options = pcl_hfl_tools::descriptorReadOptions(assume_model, "pcl_hfl_index");
  for (std::size_t i = 0; merge && i < inputs.size(); ++i) {
    const auto& path = inputs[i];
    const auto shard = retrieval::DescriptorIndex::load(path);
    // The merged map searches in the first shard's mode (or the one given), with a structure built over all rows.
    if (i == 0) index.setParams(pcl_hfl_tools::applyIndexOptions(index_opts, shard.getParams()));
    try {
      index.add(shard);
    } catch (const InvalidInputError& e) {
      throw InvalidInputError(path + ": " + e.what());
    }
    pcl_hfl_tools::logInfo("pcl_hfl_index: " + path + ": " + std::to_string(shard.size()) + " descriptors");
  }
  for (const auto& path : merge ? std::vector<std::string>() : inputs) {
    const io::DescriptorSet set = io::readDescriptorFile(path, read_options);
    try {
      index.add(set);
    } catch (const InvalidInputError& e) {
      throw InvalidInputError(path + ": " + e.what());
    }
    pcl_hfl_tools::logInfo("pcl_hfl_index: " + path + ": " + std::to_string(set.size()) + " descriptors");
  }
  if (!positions.empty()) {
    if (!format) format = datasets::detectPoseFileFormat(positions);
    std::vector<std::string> names(index.size());
    for (std::size_t i = 0; i < index.size(); ++i) names[i] = index.getName(i);
    const auto records = datasets::readMapPoses(positions, *format, names);
    const std::size_t matched = index.attachPositions(records);
    std::size_t poses = 0;
    for (const auto& r : records) poses += r.position.has_orientation;
    pcl_hfl_tools::logInfo("pcl_hfl_index: " + positions + " (" + datasets::toString(*format) + "): " +
                           std::to_string(matched) + " of " + std::to_string(records.size()) +
                           (poses ? " poses" : " positions") + " matched a descriptor name");
  }
  const std::filesystem::path out(output);
  io::removeStaleTemporaries(out.parent_path().string(), {out.filename().string()});
  index.save(output);
  pcl_hfl_tools::logInfo("pcl_hfl_index: wrote " + output + " (" + std::to_string(index.size()) +
                         " descriptors, mode " + retrieval::toString(index.getParams().mode) + ")");
  return pcl_hfl_tools::kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  return pcl_hfl_tools::runTool("pcl_hfl_index", [&] { return run(argc, argv); });
}
