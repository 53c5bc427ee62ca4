#pragma once
/** \file atomic_file.h All-or-nothing file writes: write a temporary file beside the target, then rename it. */
#include <fstream>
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

/** Convenience: atomically replace `path` with `bytes`. */
void writeFileAtomically(const std::string& path, const std::string& bytes);

/** Read a whole file. \throws IOError. */
std::string readFile(const std::string& path);

}  // namespace io
}  // namespace pcl_hfl
