// Small hand-made nuScenes datasets for the reader's tests, built record by record so that
// every expected value is known by construction.
#ifndef BEVEL_DATASETS_NUSCENES_TEST_SMALL_DATASET_H_
#define BEVEL_DATASETS_NUSCENES_TEST_SMALL_DATASET_H_

#include <cstdint>
#include <string>
#include <vector>

#include "base/geometry/rigid_transform.h"
#include "datasets/nuscenes/dataset_builder.h"

namespace bevel::nuscenes::testing {

inline constexpr char kVersion[] = "v1.0-handmade";
inline constexpr int64_t kStartUs = 1'532'402'927'647'951;  // like the real keyframe's
inline constexpr int64_t kKeyframeStepUs = 500'000;

// One scene of `num_samples` keyframes, 2 Hz; LIDAR_TOP with `sweeps_between` sweeps between
// keyframes; the six cameras at keyframes. The ego starts at (100, 200, 0) with heading
// ego_yaw_rad and drives straight ahead at ego_speed_mps.
struct SmallDataset {
  explicit SmallDataset(int num_samples = 6, int sweeps_between = 1, double ego_speed_mps = 5.0,
                        const std::string& scene_name = "scene-0061", double ego_yaw_rad = 0.0);

  // Ego pose at a time.
  geometry::RigidTransform EgoAt(int64_t timestamp_us) const;
  // Adds a car track at constant global velocity, one annotation per listed keyframe (all
  // when empty), starting at `start_global` at the first keyframe's time.
  int32_t AddCar(const Eigen::Vector3d& start_global, const Eigen::Vector2d& velocity_mps,
                 std::vector<int> keyframes = {}, const std::string& category = "vehicle.car");
  // Writes tables, map and one .pcd.bin per LIDAR_TOP sample_data, whose points are
  // `points_of(k)` for the k-th lidar sample_data (5 floats a point).
  std::string Write(const std::string& dir) const;

  DatasetBuilder builder{42};
  DatasetBuilder::Rig rig;
  int32_t scene = 0;
  std::vector<int32_t> samples;
  std::vector<int32_t> lidar_sample_data;  // time order, keyframes and sweeps
  double ego_speed_mps;
  double ego_yaw_rad;
  // Default: 3 points per sweep, one of them tagged with the sweep's number in intensity.
  std::vector<std::vector<float>> lidar_points;
};

}  // namespace bevel::nuscenes::testing

#endif  // BEVEL_DATASETS_NUSCENES_TEST_SMALL_DATASET_H_
