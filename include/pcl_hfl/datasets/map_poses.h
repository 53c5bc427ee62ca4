// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file map_poses.h The poses of a map's entries, from the files mapping pipelines write: a positions CSV, a dataset
 *  manifest, a KITTI pose file or a TUM trajectory, matched to the entries' names (docs/loop_closure.md). */
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include <pcl_hfl/retrieval/positions.h>

namespace pcl_hfl {
namespace datasets {

enum class PoseFileFormat {
  kPositions,  ///< CSV `name,x,y[,z]` with optional `qx,qy,qz,qw` columns: by name
  kManifest,   ///< dataset manifest CSV (`file,x,y,z,...,qx,qy,qz,qw`): the entry named as the file column
  kKitti,      ///< 12 numbers per line (3x4 map_T_sensor): line i (from 0) is the entry whose file stem is i (000012)
  kTum,        ///< `time tx ty tz qx qy qz qw`: the entry whose file stem is that time (to 1 ms)
};

/** "positions", "manifest", "kitti", "tum". \throws InvalidInputError naming the known ones. */
PoseFileFormat parsePoseFileFormat(const std::string& name);
const char* toString(PoseFileFormat format);

/** The format of a pose file from its first line that is not blank or a comment: a header with "file" is a
 *  manifest, one with "name" (or a first field that is not a number) a positions CSV, 12 numbers KITTI, 8 TUM.
 *  \throws IOError, FormatError when it is none of them. */
PoseFileFormat detectPoseFileFormat(const std::string& path);

/** The number or time a name stands for: its file name without a trailing extension that is not numeric
 *  ("scans/000012.pcd" -> "000012", "1597042001.123456.pcd" -> "1597042001.123456"). */
std::string nameStem(const std::string& name);

/** The frame number a name stands for: a stem of digits only, at most 12 ("000012.pcd" -> 12); none otherwise. */
std::optional<std::size_t> frameNumberOf(const std::string& name);

/** The time a name stands for: a stem that is a finite number ("1597042001.123456.pcd"); none otherwise. */
std::optional<double> timeOf(const std::string& name);

/** The time of every name: with an empty \p times_file its stem (timeOf), otherwise line i of the times file
 *  (datasets::readTimes, one time per frame) for the name of frame number i (frameNumberOf).
 *  \throws InvalidInputError naming the first name that has no time, IOError / FormatError for the times file. */
std::vector<double> timesOfNames(const std::vector<std::string>& names, const std::string& times_file);

/** The pose records of the entries named \p names, read from \p path: every row of a positions CSV or manifest (the
 *  index keeps those whose name it holds), and for KITTI and TUM files one record per name whose stem is a line
 *  number or a time of the file. Records of KITTI, TUM and manifests with orientations are full poses.
 *  \throws IOError, FormatError naming file:line, InvalidInputError for a TUM or KITTI file no name matches. */
std::vector<retrieval::PositionRecord> readMapPoses(const std::string& path, PoseFileFormat format,
                                                    const std::vector<std::string>& names);

}  // namespace datasets
}  // namespace pcl_hfl
