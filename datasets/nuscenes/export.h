// What `//tools:nuscenes_export` writes, for Python users and for cross-checking bevel against
// the official devkit (see tools/README.md for a devkit script that compares them):
//   velocities.csv   token,vx,vy,vz for every sample_annotation: box_velocity, global, m/s
//   multisweep/<sample_token>.npy        float32 (4, P): x, y, z, intensity, LIDAR_TOP frame
//   multisweep/<sample_token>_times.npy  float32 (1, P): time lags, s
//   visibility.csv   annotation_token,camera,visible (box_in_image ANY, 1 or 0)
// The multisweep and visibility files cover the first N keyframes ordered by scene name, then
// timestamp.
#ifndef BEVEL_DATASETS_NUSCENES_EXPORT_H_
#define BEVEL_DATASETS_NUSCENES_EXPORT_H_

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"

namespace bevel::nuscenes {

struct ExportOptions {
  int samples = 10;
  int nsweeps = 10;
};

struct ExportSummary {
  int64_t annotations = 0;
  int64_t nan_velocities = 0;
  int samples = 0;
  int64_t points = 0;
  int64_t visibility_rows = 0;
};

// Keyframes ordered by (scene name, timestamp); the first `n` (all when n exceeds them).
std::vector<int32_t> FirstKeyframes(const NuScenes& nusc, int n);

// Writes the files above into `out_dir`, all or nothing: into a staging sibling that replaces
// `out_dir` whole when every file is written. A failed or killed export leaves `out_dir` as it
// was. `out_dir` must be new, empty or an earlier export.
absl::StatusOr<ExportSummary> ExportForPython(
    const NuScenes& nusc, const ExportOptions& options, const std::string& out_dir,
    const std::function<void(int done, int total)>& progress = nullptr);

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_EXPORT_H_
