// LiDAR point clouds in nuScenes' `.pcd.bin` layout: float32 little-endian, 5 columns per point
// (x, y, z, intensity 0-255, ring index), in the sensor frame.
//
//   BEVEL_ASSIGN_OR_RETURN(PointCloud cloud, ReadPcdBin(path));
//   for (std::size_t i = 0; i < cloud.size(); ++i) use(cloud.x(i), cloud.y(i), cloud.z(i));
#ifndef BEVEL_DATASETS_NUSCENES_POINT_CLOUD_H_
#define BEVEL_DATASETS_NUSCENES_POINT_CLOUD_H_

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace bevel::nuscenes {

inline constexpr std::size_t kPcdBinColumns = 5;

// The largest point file read by default: a nuScenes LIDAR_TOP sweep is about 0.7 MB. The
// default of InputConfig.max_point_file_mib (learning/learning_config.cc), which may raise it.
inline constexpr int kDefaultMaxPointFileMib = 64;

// How large a point file may be, and the config field that says so (for the error).
struct PointFileLimit {
  std::uint64_t max_bytes = std::uint64_t{kDefaultMaxPointFileMib} << 20;
  std::string field = "the default point-file limit, datasets/nuscenes/point_cloud.h";
};

// Points as the devkit's LidarPointCloud keeps them: x, y, z, intensity (the ring column is
// dropped), 4 floats per point, plus an optional per-point time lag in seconds.
struct PointCloud {
  static constexpr std::size_t kStride = 4;
  std::vector<float> xyzi;
  // Empty, or one per point: reference time minus the time of the sweep the point came from.
  std::vector<float> time_lag_s;

  std::size_t size() const { return xyzi.size() / kStride; }
  float x(std::size_t i) const { return xyzi[i * kStride]; }
  float y(std::size_t i) const { return xyzi[i * kStride + 1]; }
  float z(std::size_t i) const { return xyzi[i * kStride + 2]; }
  float intensity(std::size_t i) const { return xyzi[i * kStride + 3]; }
};

// Reads a `.pcd.bin`. Errors name the file: kNotFound when absent, kResourceExhausted when it is
// larger than `limit` (checked before it is read), kDataLoss when its size is not a multiple of
// 20 bytes (truncated), kInvalidArgument naming the point and column when a value is not finite.
absl::StatusOr<PointCloud> ReadPcdBin(const std::string& path, const PointFileLimit& limit = {});

// Writes `points` (kPcdBinColumns floats per point) as a `.pcd.bin`, atomically.
absl::Status WritePcdBin(const std::string& path, const std::vector<float>& points);

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_POINT_CLOUD_H_
