// Thin C ABI over Debian's libpcl for sg-pointcloud's cross-checks and benchmarks.
// Every entry point catches C++ exceptions and reports them through sgpcl_last_error().
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <exception>
#include <string>
#include <vector>

#include <pcl/PCLPointCloud2.h>
#include <pcl/conversions.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/extract_clusters.h>

namespace {
thread_local std::string g_last_error;

int fail(const std::string& message) {
  g_last_error = message;
  return 1;
}

template <typename PointT>
bool all_finite(const pcl::PointCloud<PointT>& cloud) {
  for (const auto& p : cloud.points) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) return false;
  }
  return true;
}
}  // namespace

struct sgpcl_cloud {
  pcl::PointCloud<pcl::PointXYZ>::Ptr xyz;        // set when the cloud has no colour
  pcl::PointCloud<pcl::PointXYZRGB>::Ptr xyzrgb;  // set when the cloud has colour
};

struct sgpcl_indices {
  pcl::Indices indices;
};

struct sgpcl_clusters {
  std::vector<pcl::PointIndices> clusters;
};

extern "C" {

const char* sgpcl_last_error(void) { return g_last_error.c_str(); }

sgpcl_cloud* sgpcl_cloud_new(const float* xyz, const std::uint8_t* rgb, std::size_t n) {
  try {
    auto* cloud = new sgpcl_cloud();
    if (rgb != nullptr) {
      cloud->xyzrgb.reset(new pcl::PointCloud<pcl::PointXYZRGB>());
      cloud->xyzrgb->resize(n);
      for (std::size_t i = 0; i < n; ++i) {
        auto& p = (*cloud->xyzrgb)[i];
        p.x = xyz[3 * i];
        p.y = xyz[3 * i + 1];
        p.z = xyz[3 * i + 2];
        p.r = rgb[3 * i];
        p.g = rgb[3 * i + 1];
        p.b = rgb[3 * i + 2];
        p.a = 255;
      }
      cloud->xyzrgb->width = static_cast<std::uint32_t>(n);
      cloud->xyzrgb->height = 1;
      cloud->xyzrgb->is_dense = all_finite(*cloud->xyzrgb);
    } else {
      cloud->xyz.reset(new pcl::PointCloud<pcl::PointXYZ>());
      cloud->xyz->resize(n);
      for (std::size_t i = 0; i < n; ++i) {
        auto& p = (*cloud->xyz)[i];
        p.x = xyz[3 * i];
        p.y = xyz[3 * i + 1];
        p.z = xyz[3 * i + 2];
      }
      cloud->xyz->width = static_cast<std::uint32_t>(n);
      cloud->xyz->height = 1;
      cloud->xyz->is_dense = all_finite(*cloud->xyz);
    }
    return cloud;
  } catch (const std::exception& e) {
    fail(e.what());
    return nullptr;
  }
}

void sgpcl_cloud_free(sgpcl_cloud* cloud) { delete cloud; }

std::size_t sgpcl_cloud_size(const sgpcl_cloud* cloud) {
  return cloud->xyzrgb ? cloud->xyzrgb->size() : cloud->xyz->size();
}

int sgpcl_cloud_has_rgb(const sgpcl_cloud* cloud) { return cloud->xyzrgb ? 1 : 0; }

void sgpcl_cloud_copy(const sgpcl_cloud* cloud, float* xyz_out, std::uint8_t* rgb_out) {
  if (cloud->xyzrgb) {
    const auto& c = *cloud->xyzrgb;
    for (std::size_t i = 0; i < c.size(); ++i) {
      xyz_out[3 * i] = c[i].x;
      xyz_out[3 * i + 1] = c[i].y;
      xyz_out[3 * i + 2] = c[i].z;
      if (rgb_out != nullptr) {
        rgb_out[3 * i] = c[i].r;
        rgb_out[3 * i + 1] = c[i].g;
        rgb_out[3 * i + 2] = c[i].b;
      }
    }
  } else {
    const auto& c = *cloud->xyz;
    for (std::size_t i = 0; i < c.size(); ++i) {
      xyz_out[3 * i] = c[i].x;
      xyz_out[3 * i + 1] = c[i].y;
      xyz_out[3 * i + 2] = c[i].z;
    }
  }
}

int sgpcl_voxel_grid(const sgpcl_cloud* cloud, float lx, float ly, float lz,
                     unsigned min_points_per_voxel, sgpcl_cloud** out) {
  try {
    auto* result = new sgpcl_cloud();
    if (cloud->xyzrgb) {
      result->xyzrgb.reset(new pcl::PointCloud<pcl::PointXYZRGB>());
      pcl::VoxelGrid<pcl::PointXYZRGB> grid;
      grid.setInputCloud(cloud->xyzrgb);
      grid.setLeafSize(lx, ly, lz);
      grid.setMinimumPointsNumberPerVoxel(min_points_per_voxel);
      grid.filter(*result->xyzrgb);
    } else {
      result->xyz.reset(new pcl::PointCloud<pcl::PointXYZ>());
      pcl::VoxelGrid<pcl::PointXYZ> grid;
      grid.setInputCloud(cloud->xyz);
      grid.setLeafSize(lx, ly, lz);
      grid.setMinimumPointsNumberPerVoxel(min_points_per_voxel);
      grid.filter(*result->xyz);
    }
    *out = result;
    return 0;
  } catch (const std::exception& e) {
    return fail(e.what());
  }
}

int sgpcl_statistical_outlier_removal(const sgpcl_cloud* cloud, int mean_k, double std_mul,
                                      sgpcl_indices** out) {
  try {
    auto* result = new sgpcl_indices();
    if (cloud->xyzrgb) {
      pcl::StatisticalOutlierRemoval<pcl::PointXYZRGB> sor;
      sor.setInputCloud(cloud->xyzrgb);
      sor.setMeanK(mean_k);
      sor.setStddevMulThresh(std_mul);
      sor.filter(result->indices);
    } else {
      pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
      sor.setInputCloud(cloud->xyz);
      sor.setMeanK(mean_k);
      sor.setStddevMulThresh(std_mul);
      sor.filter(result->indices);
    }
    *out = result;
    return 0;
  } catch (const std::exception& e) {
    return fail(e.what());
  }
}

int sgpcl_euclidean_clusters(const sgpcl_cloud* cloud, double tolerance, unsigned min_size,
                             unsigned max_size, sgpcl_clusters** out) {
  try {
    auto* result = new sgpcl_clusters();
    if (cloud->xyzrgb) {
      pcl::search::KdTree<pcl::PointXYZRGB>::Ptr tree(new pcl::search::KdTree<pcl::PointXYZRGB>);
      pcl::EuclideanClusterExtraction<pcl::PointXYZRGB> ec;
      ec.setClusterTolerance(tolerance);
      ec.setMinClusterSize(min_size);
      ec.setMaxClusterSize(max_size);
      ec.setSearchMethod(tree);
      ec.setInputCloud(cloud->xyzrgb);
      ec.extract(result->clusters);
    } else {
      pcl::search::KdTree<pcl::PointXYZ>::Ptr tree(new pcl::search::KdTree<pcl::PointXYZ>);
      pcl::EuclideanClusterExtraction<pcl::PointXYZ> ec;
      ec.setClusterTolerance(tolerance);
      ec.setMinClusterSize(min_size);
      ec.setMaxClusterSize(max_size);
      ec.setSearchMethod(tree);
      ec.setInputCloud(cloud->xyz);
      ec.extract(result->clusters);
    }
    *out = result;
    return 0;
  } catch (const std::exception& e) {
    return fail(e.what());
  }
}

std::size_t sgpcl_indices_size(const sgpcl_indices* indices) { return indices->indices.size(); }

void sgpcl_indices_copy(const sgpcl_indices* indices, std::int32_t* out) {
  for (std::size_t i = 0; i < indices->indices.size(); ++i) out[i] = indices->indices[i];
}

void sgpcl_indices_free(sgpcl_indices* indices) { delete indices; }

std::size_t sgpcl_clusters_count(const sgpcl_clusters* clusters) { return clusters->clusters.size(); }

std::size_t sgpcl_cluster_size(const sgpcl_clusters* clusters, std::size_t i) {
  return clusters->clusters[i].indices.size();
}

void sgpcl_cluster_copy(const sgpcl_clusters* clusters, std::size_t i, std::int32_t* out) {
  const auto& idx = clusters->clusters[i].indices;
  for (std::size_t j = 0; j < idx.size(); ++j) out[j] = idx[j];
}

void sgpcl_clusters_free(sgpcl_clusters* clusters) { delete clusters; }

int sgpcl_load_pcd(const char* path, sgpcl_cloud** out) {
  try {
    pcl::PCLPointCloud2 blob;
    if (pcl::io::loadPCDFile(path, blob) != 0) {
      return fail(std::string("pcl::io::loadPCDFile failed for ") + path);
    }
    bool has_rgb = false;
    for (const auto& f : blob.fields) {
      if (f.name == "rgb" || f.name == "rgba") has_rgb = true;
    }
    auto* result = new sgpcl_cloud();
    if (has_rgb) {
      result->xyzrgb.reset(new pcl::PointCloud<pcl::PointXYZRGB>());
      pcl::fromPCLPointCloud2(blob, *result->xyzrgb);
    } else {
      result->xyz.reset(new pcl::PointCloud<pcl::PointXYZ>());
      pcl::fromPCLPointCloud2(blob, *result->xyz);
    }
    *out = result;
    return 0;
  } catch (const std::exception& e) {
    return fail(e.what());
  }
}

// mode: 0 ascii, 1 binary, 2 binary_compressed.
int sgpcl_save_pcd(const char* path, const sgpcl_cloud* cloud, int mode) {
  try {
    int rc = 0;
    pcl::PCDWriter writer;
    if (cloud->xyzrgb) {
      rc = mode == 2 ? writer.writeBinaryCompressed(path, *cloud->xyzrgb)
                     : writer.write(path, *cloud->xyzrgb, mode == 1);
    } else {
      rc = mode == 2 ? writer.writeBinaryCompressed(path, *cloud->xyz)
                     : writer.write(path, *cloud->xyz, mode == 1);
    }
    if (rc != 0) return fail(std::string("pcl::PCDWriter failed for ") + path);
    return 0;
  } catch (const std::exception& e) {
    return fail(e.what());
  }
}

}  // extern "C"
