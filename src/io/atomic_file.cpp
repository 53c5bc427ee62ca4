#include <pcl_hfl/io/atomic_file.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <sstream>

#include <fcntl.h>
#include <unistd.h>

#include <pcl_hfl/exceptions.h>

namespace pcl_hfl {
namespace io {

namespace {
std::atomic<unsigned> g_tmp_counter{0};
}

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
