// SPDX-License-Identifier: BSD-3-Clause
#include <pcl_hfl/io/atomic_file.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <regex>
#include <sstream>

#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace io {

namespace {

std::atomic<unsigned> g_tmp_counter{0};

/** The writer's process id when \p name is `<target>.tmp.<pid>.<n>` for one of \p targets (any, if empty), else 0. */
pid_t temporaryWriter(const std::string& name, const std::set<std::string>& targets) {
  static const std::regex kTemporary(R"((.+)\.tmp\.([0-9]{1,9})\.[0-9]+)");
  std::smatch m;
  if (!std::regex_match(name, m, kTemporary) || (!targets.empty() && !targets.count(m[1]))) return 0;
  return static_cast<pid_t>(std::stol(m[2]));
}

}  // namespace

AtomicFileWriter::AtomicFileWriter(const std::string& path) : path_(path) {
  std::ostringstream name;
  name << path << ".tmp." << ::getpid() << "." << g_tmp_counter++;
  tmp_path_ = name.str();
  out_.open(tmp_path_, std::ios::binary | std::ios::trunc);
  if (!out_) throw IOError("cannot create '" + tmp_path_ + "': " + std::strerror(errno));
}

AtomicFileWriter::~AtomicFileWriter() {
  if (!committed_) {
    out_.close();
    std::remove(tmp_path_.c_str());
  }
}

void AtomicFileWriter::commit() {
  out_.flush();
  if (!out_) throw IOError("cannot write '" + tmp_path_ + "'");
  out_.close();
  // fsync so that a crash after rename cannot expose an empty file.
  const int fd = ::open(tmp_path_.c_str(), O_RDONLY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
  if (std::rename(tmp_path_.c_str(), path_.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    std::remove(tmp_path_.c_str());
    throw IOError("cannot rename '" + tmp_path_ + "' to '" + path_ + "': " + reason);
  }
  committed_ = true;
}

std::size_t removeStaleTemporaries(const std::string& dir, const std::set<std::string>& targets) {
  DIR* d = ::opendir(dir.empty() ? "." : dir.c_str());
  if (!d) return 0;
  std::size_t removed = 0;
  while (const dirent* e = ::readdir(d)) {
    const pid_t writer = temporaryWriter(e->d_name, targets);
    // kill(pid, 0) fails with ESRCH only when no such process exists (EPERM: it runs under another user).
    if (writer > 0 && ::kill(writer, 0) != 0 && errno == ESRCH &&
        std::remove(((dir.empty() ? std::string(".") : dir) + "/" + e->d_name).c_str()) == 0)
      ++removed;
  }
  ::closedir(d);
  return removed;
}

FileUpdateLock::FileUpdateLock(const std::string& path) {
  while (true) {
    fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd_ < 0) throw IOError("cannot open '" + path + "' to lock it: " + std::strerror(errno));
    int rc;
    while ((rc = ::flock(fd_, LOCK_EX)) != 0 && errno == EINTR) {}
    if (rc != 0) {
      const std::string reason = std::strerror(errno);
      ::close(fd_);
      throw IOError("cannot lock '" + path + "': " + reason);
    }
    struct stat locked, now;
    if (::fstat(fd_, &locked) == 0 && ::stat(path.c_str(), &now) == 0 && locked.st_dev == now.st_dev &&
        locked.st_ino == now.st_ino)
      return;
    ::close(fd_);  // replaced (or removed) while we waited: lock what the path names now
  }
}

FileUpdateLock::~FileUpdateLock() { ::close(fd_); }

void writeFileAtomically(const std::string& path, const std::string& bytes) {
  AtomicFileWriter writer(path);
  writer.stream().write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  writer.commit();
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IOError("cannot open '" + path + "': " + std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) throw IOError("cannot read '" + path + "'");
  return ss.str();
}

}  // namespace io
}  // namespace pcl_hfl
