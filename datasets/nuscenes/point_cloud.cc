#include "datasets/nuscenes/point_cloud.h"

#include <cmath>
#include <cstdio>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "base/file.h"
#include "base/status_macros.h"

namespace bevel::nuscenes {

static_assert(sizeof(float) == 4, "pcd.bin holds IEEE float32");

absl::StatusOr<PointCloud> ReadPcdBin(const std::string& path, const PointFileLimit& limit) {
  BEVEL_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path, limit.max_bytes, limit.field));
  constexpr std::size_t kPointBytes = kPcdBinColumns * sizeof(float);
  if (bytes.size() % kPointBytes != 0) {
    return absl::DataLossError(
        absl::StrCat(path, ": ", bytes.size(), " bytes is not a whole number of 20-byte points (",
                     bytes.size() / kPointBytes, " points and ", bytes.size() % kPointBytes,
                     " bytes): truncated or not a nuScenes .pcd.bin"));
  }
  const std::size_t count = bytes.size() / kPointBytes;
  if (count == 0) {
    // The devkit reads it as a sweep with no points; say so rather than pass it silently.
    std::fprintf(stderr, "warning: %s: 0 bytes, read as a sweep with no points\n", path.c_str());
  }
  PointCloud cloud;
  cloud.xyzi.resize(count * PointCloud::kStride);
  const char* src = bytes.data();
  static constexpr const char* kColumns[] = {"x", "y", "z", "intensity"};
  for (std::size_t i = 0; i < count; ++i) {
    float row[kPcdBinColumns];
    std::memcpy(row, src + i * kPointBytes, kPointBytes);
    for (std::size_t c = 0; c < PointCloud::kStride; ++c) {
      if (!std::isfinite(row[c])) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": point ", i, " column ", kColumns[c], " is ", row[c]));
      }
      cloud.xyzi[i * PointCloud::kStride + c] = row[c];
    }
  }
  return cloud;
}

absl::Status WritePcdBin(const std::string& path, const std::vector<float>& points) {
  if (points.size() % kPcdBinColumns != 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": ", points.size(), " floats is not a multiple of 5 columns"));
  }
  return WriteFileAtomically(path, absl::string_view(reinterpret_cast<const char*>(points.data()),
                                                     points.size() * sizeof(float)));
}

}  // namespace bevel::nuscenes
