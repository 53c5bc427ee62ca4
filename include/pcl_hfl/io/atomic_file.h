// SPDX-License-Identifier: BSD-3-Clause
#pragma once
/** \file atomic_file.h All-or-nothing file writes: write a temporary file beside the target, then rename it. */
#include <fstream>
#include <set>
#include <string>

namespace pcl_hfl {
namespace io {

/** Writes to `<path>.tmp.<pid>.<n>` and renames onto `path` in commit(). Destroying an uncommitted writer removes the
 *  temporary, so a failed or killed run never leaves a half-written target. */
class AtomicFileWriter {
 public:
  /** \throws IOError if the temporary cannot be created. */
  explicit AtomicFileWriter(const std::string& path);
  ~AtomicFileWriter();
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

  std::ostream& stream() { return out_; }
  /** Flush, sync and rename. \throws IOError on any failure (the target is then untouched). */
  void commit();

 private:
  std::string path_;
  std::string tmp_path_;
  std::ofstream out_;
  bool committed_ = false;
};

/** Removes the temporaries `<target>.tmp.<pid>.<n>` that killed writers left in \p dir, for the file names in
 *  \p targets (every target when empty). A temporary whose process still runs is kept (it is being written).
 *  Returns how many were removed; an unreadable directory removes nothing. */
std::size_t removeStaleTemporaries(const std::string& dir, const std::set<std::string>& targets = {});

/** An exclusive advisory lock (flock) for a read-modify-write of \p path, such as appending to an index: blocks
 *  while another process holds it. Writers replace the file by rename, so after acquiring the lock the path is
 *  checked to still name the locked file; if it was replaced meanwhile, the new file is locked instead. Held until
 *  destruction. \throws IOError if \p path cannot be opened. */
class FileUpdateLock {
 public:
  explicit FileUpdateLock(const std::string& path);
  ~FileUpdateLock();
  FileUpdateLock(const FileUpdateLock&) = delete;
  FileUpdateLock& operator=(const FileUpdateLock&) = delete;

 private:
  int fd_ = -1;
};

/** Convenience: atomically replace `path` with `bytes`. */
void writeFileAtomically(const std::string& path, const std::string& bytes);

/** Read a whole file. \throws IOError. */
std::string readFile(const std::string& path);

}  // namespace io
}  // namespace pcl_hfl
