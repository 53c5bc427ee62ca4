// Builds an octree of a synthetic cloud through the installed library, and checks the shipped data is found.
#include <cstdio>
#include <sys/stat.h>

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <pcl_hfl/filters/cylindrical_coordinates.h>
#include <pcl_hfl/filters/preprocessing.h>
#include <pcl_hfl/octree/octree.h>

int main() {
  pcl_hfl::PointMatrix points(1000, 3);
  for (int i = 0; i < 1000; ++i) points.row(i) << 0.01f * (i % 10), 0.01f * ((i / 10) % 10), 0.01f * (i / 100);
  pcl_hfl::PreprocessingOptions options;
  pcl_hfl::Octree octree(5);
  octree.build({pcl_hfl::preparePoints(points, options)});
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->push_back(pcl::PointXYZ(0.1f, 0.2f, 0.3f));
  pcl_hfl::CylindricalCoordinates<pcl::PointXYZ> cyl;
  cyl.setInputCloud(cloud);
  pcl::PointCloud<pcl::PointXYZ> out;
  cyl.filter(out);
  struct stat st;
  const bool data_ok = ::stat(PCL_HFL_INSTALLED_DATA_DIR "/models", &st) == 0;
  std::printf("consumer: %zu leaves at depth 5, cylindrical rho'=%.4f, data dir %s\n", octree.getLevel(5).size(),
              out[0].x, data_ok ? "found" : "MISSING");
  return octree.getLevel(5).size() == 1000 && out.size() == 1 && data_ok ? 0 : 1;
}
