// Multi-sweep LiDAR accumulation with the devkit's semantics (LidarPointCloud.
// from_file_multisweep): start at a sample's keyframe sample_data of `channel`, follow prev
// links, nsweeps in total including the keyframe, stopping early at the start of the scene.
// Each sweep first drops the points with |x| < min_distance AND |y| < min_distance (a square in
// its own sensor frame), then moves by ref_from_car * car_from_global(ref ego pose) *
// global_from_car(sweep ego pose) * car_from_sweep(sweep calibration), composed in double
// precision and stored as float32. Each point's time lag is
// 1e-6 * ref_timestamp - 1e-6 * sweep_timestamp, in seconds.
#ifndef BEVEL_DATASETS_NUSCENES_SWEEPS_H_
#define BEVEL_DATASETS_NUSCENES_SWEEPS_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "base/geometry/rigid_transform.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/point_cloud.h"

namespace bevel::nuscenes {

enum class SweepFrame {
  // The reference keyframe's sensor frame, as the devkit returns.
  kReferenceSensor,
  // The reference keyframe's ego frame (the BEV's frame), reached in one rounding.
  kReferenceEgo,
};

struct SweepOptions {
  std::string channel = "LIDAR_TOP";
  int nsweeps = 10;
  double min_distance_m = 1.0;
  SweepFrame frame = SweepFrame::kReferenceSensor;
  PointFileLimit point_file_limit;
};

// Reads and accumulates the sweeps for `sample`. Errors name the point file.
absl::StatusOr<PointCloud> AccumulateSweeps(const NuScenes& nusc, int32_t sample,
                                            const SweepOptions& options = {});

// The same on point clouds already in memory: `sweeps[k]` is the k-th sweep (0 = keyframe)
// in its own sensor frame, with T_ref_from_sweep[k] the transform to the output frame and
// time_lag_s[k] its lag. Exposed for benchmarks and for the synthetic pipeline.
void AccumulateLoaded(const std::vector<const PointCloud*>& sweeps,
                      const std::vector<Eigen::Matrix4d>& T_ref_from_sweep,
                      const std::vector<double>& time_lag_s, double min_distance_m,
                      PointCloud* out);

// A sweep's sensor frame to the reference ego frame, car_from_global (the reference ego pose's
// inverse) * global_from_car (the sweep's ego pose) * car_from_sweep (its calibration),
// multiplied left to right as the devkit's reduce(np.dot, [...]) does. The online refiner
// (learning/refiner) uses it too, so that its BEVs equal the offline ones bit for bit.
Eigen::Matrix4d RefEgoFromSweep(const Eigen::Matrix4d& car_from_global,
                                const Eigen::Matrix4d& global_from_car,
                                const Eigen::Matrix4d& car_from_sweep);

// Transforms of a sample_data: its sensor in its ego frame, and its ego in the global frame.
geometry::RigidTransform EgoFromSensor(const NuScenes& nusc, const SampleData& sd);
geometry::RigidTransform GlobalFromEgo(const NuScenes& nusc, const SampleData& sd);

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_SWEEPS_H_
