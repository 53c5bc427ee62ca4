#include <pcl_hfl/io/pcd_writer.h>

#include <pcl_hfl/io/atomic_file.h>

namespace pcl_hfl {
namespace io {

void writePointsPCD(const std::string& path, const PointMatrix& points) {
  AtomicFileWriter writer(path);
  const auto n = points.rows();
  writer.stream() << "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\n"
                  << "COUNT 1 1 1\nWIDTH " << n << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << n
                  << "\nDATA binary\n";
  // PointMatrix is row-major N x 3 float: exactly the binary records.
  writer.stream().write(reinterpret_cast<const char*>(points.data()),
                        static_cast<std::streamsize>(n * 3 * sizeof(float)));
  writer.commit();
}

}  // namespace io
}  // namespace pcl_hfl
