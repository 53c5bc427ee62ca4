// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file official_pickles.h The dataset pickles of the official HOTFormerLoc / MinkLoc3D code (spec §6): evaluation
 *  sets (`*_evaluation_database.pickle`, `*_evaluation_query.pickle`) and training tuples
 *  (`*_training_queries_*.pickle`), read without executing anything and written so that the official Python code
 *  loads them. Layouts: docs/datasets.md. */
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <pcl_hfl/datasets/dataset_manifest.h>
#include <pcl_hfl/evaluation/place_recognition_evaluation.h>

namespace pcl_hfl {
namespace datasets {

/** One element of an evaluation set: `{'query': relpath, 'northing': y, 'easting': x, m: [indices], ...}`. */
struct EvaluationElement {
  std::string query;  ///< cloud path relative to the dataset root
  double northing = 0.0;
  double easting = 0.0;
  /** Query pickles only: for every other set m, the indices (into set m) of its true neighbours. */
  std::map<int, std::vector<int>> true_neighbours;
};

/** One run (folder) of a location; element i is the dict's key i. */
using EvaluationSet = std::vector<EvaluationElement>;

/** Reads a database or query pickle: a list of dicts keyed 0..n-1. Keys other than 'query', 'northing', 'easting'
 *  and integers are ignored. \throws IOError, FormatError (naming the file) for another layout or a forbidden
 *  global. */
std::vector<EvaluationSet> readEvaluationPickle(const std::string& path);

/** Writes \p sets in that layout (plain floats and int lists; pickle protocol 5), atomically. Neighbour lists are
 *  written for the keys present in each element's true_neighbours. \throws IOError. */
void writeEvaluationPickle(const std::string& path, const std::vector<EvaluationSet>& sets);

/** One `datasets.base_datasets.TrainingTuple`. */
struct OfficialTrainingTuple {
  std::int64_t id = 0;
  std::int64_t timestamp = 0;              ///< microseconds in the official generators
  std::string rel_scan_filepath;           ///< relative to the dataset root
  std::vector<std::int64_t> positives;     ///< ids, never the tuple itself
  std::vector<std::int64_t> non_negatives; ///< ids, sorted, the tuple itself included
  double northing = 0.0, easting = 0.0;    ///< `position` = [northing, easting]
};

/** Reads `{id: TrainingTuple}`; the result is in id order and the ids are exactly 0..n-1 (positives index it).
 *  \throws IOError, FormatError for another layout, ids out of order, neighbours out of range, forbidden globals. */
std::vector<OfficialTrainingTuple> readTrainingPickle(const std::string& path);

/** Writes `{id: TrainingTuple}` with int64 numpy arrays and a float64 position, as the official generators do
 *  (pickle protocol 5), atomically. \throws IOError. */
void writeTrainingPickle(const std::string& path, const std::vector<OfficialTrainingTuple>& tuples);

/** `root/rel` (just `rel` for an empty root), lexically normalized: how pickle paths name clouds. */
std::string resolveDatasetPath(const std::string& root, const std::string& rel);

/** \p path relative to \p root (both made absolute and normalized first). \throws InvalidInputError if it is not
 *  below the root. */
std::string relativeToRoot(const std::string& root, const std::string& path);

/** Manifest entries of a training pickle (file = root/rel_scan_filepath, x = easting, y = northing, time =
 *  timestamp / 1e6, split \p split) and its tuples as TrainingTuples (positives, non-negatives by entry index). */
DatasetManifest manifestFromTrainingPickle(const std::vector<OfficialTrainingTuple>& tuples, const std::string& root,
                                           const std::string& split, TrainingTuples* tuples_out);

/** Manifest entries of a database or query pickle, in set and element order: file = root/query, x = easting,
 *  y = northing, run = the set index (the pickles name no runs), split \p split; no time (the pickles hold none).
 *  True neighbours are not kept: a manifest holds positions, from which they are found again. */
DatasetManifest manifestFromEvaluationPickle(const std::vector<EvaluationSet>& sets, const std::string& root,
                                             const std::string& split);

/** The training pickle of \p entries with \p tuples (from buildTuples): ids in entry order, paths relative to
 *  \p root, timestamp = round(time * 1e6) (0 when the entry has no time). */
std::vector<OfficialTrainingTuple> trainingPickleFromManifest(const std::vector<ManifestEntry>& entries,
                                                              const TrainingTuples& tuples, const std::string& root);

/** The database and query sets of one location, as the official generators build them: one set index per run
 *  (runs of \p database and \p queries together, in order of first appearance), database set m = the database
 *  entries of run m, query set n = the query entries of run n (a set may be empty), and every query element of
 *  set n lists, for every other set m, the database elements of m within \p threshold metres (2-D, <=).
 *  \throws InvalidInputError for a non-positive threshold or a path outside \p root. */
void evaluationPicklesFromManifest(const std::vector<ManifestEntry>& database, const std::vector<ManifestEntry>& queries,
                                   double threshold, const std::string& root, std::vector<EvaluationSet>* database_sets,
                                   std::vector<EvaluationSet>* query_sets);

/** One location of the official evaluation (a database and a query pickle) as evaluation::NeighbourSets over
 *  descriptor names: a pickle path p names the cloud root/p, and a descriptor whose name is the same file path
 *  matches it (both made absolute against the working directory and normalized, so `a/./b.pcd` and an absolute
 *  spelling agree). The location is named after the database file without `_evaluation_database.pickle`.
 *  \throws IOError, FormatError (the pickles), InvalidInputError naming a cloud without a descriptor. */
evaluation::NeighbourSets neighbourSetsFromPickles(const std::string& database_pickle, const std::string& query_pickle,
                                                   const std::string& root,
                                                   const std::vector<std::string>& descriptor_names);

}  // namespace datasets
}  // namespace pcl_hfl
