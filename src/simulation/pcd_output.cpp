#include <pcl_hfl/simulation/pcd_output.h>

#include <sstream>

#include <pcl_hfl/exceptions.h>
#include <pcl_hfl/io/atomic_file.h>

namespace pcl_hfl {
namespace simulation {

std::string pcdHeader(const std::vector<PcdField>& fields, std::size_t points, std::size_t width, std::size_t height) {
  if (width == 0 && height == 0) {
    width = points;
    height = 1;
  }
  if (width * height != points) throw InvalidInputError("PCD: width x height differs from the point count");
  std::ostringstream h;
  h << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS";
  for (const auto& f : fields) h << ' ' << f.name;
  h << "\nSIZE";
  for (const auto& f : fields) h << ' ' << f.size();
  h << "\nTYPE";
  for (const auto& f : fields) h << ' ' << f.type;
  h << "\nCOUNT";
  for (std::size_t i = 0; i < fields.size(); ++i) h << " 1";
  h << "\nWIDTH " << width << "\nHEIGHT " << height << "\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << points
    << "\nDATA binary\n";
  return h.str();
}

void writeBinaryPcd(const std::string& path, const std::vector<PcdField>& fields, const void* records,
                    std::size_t points, std::size_t width, std::size_t height) {
  std::size_t record = 0;
  for (const auto& f : fields) {
    if (f.type != 'F' && f.type != 'U') throw InvalidInputError("PCD field '" + f.name + "': type must be F or U");
    record += f.size();
  }
  const std::string header = pcdHeader(fields, points, width, height);
  io::AtomicFileWriter out(path);
  out.stream().write(header.data(), static_cast<std::streamsize>(header.size()));
  out.stream().write(static_cast<const char*>(records), static_cast<std::streamsize>(record * points));
  out.commit();
}

void writeLabels(const std::string& path, const std::vector<std::uint8_t>& labels) {
  io::AtomicFileWriter out(path);
  out.stream().write(reinterpret_cast<const char*>(labels.data()), static_cast<std::streamsize>(labels.size()));
  out.commit();
}

}  // namespace simulation
}  // namespace pcl_hfl
