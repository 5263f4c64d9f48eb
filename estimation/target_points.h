// The LiDAR points the point-based estimators see: for every frame of a window, the keyframe's
// accumulated sweeps (devkit semantics, datasets/nuscenes/sweeps.h) moved into the target
// keyframe's ego frame (the final one's, for a causal window), keeping only the points near that
// frame's noisy box. The search region comes from the noisy box alone: ground truth never selects a
// point.
//
//   TargetPointSource source(nusc, config.lidar());
//   BEVEL_ASSIGN_OR_RETURN(std::vector<TargetPoints> pts, source.Gather(window, noisy));
#ifndef BEVEL_ESTIMATION_TARGET_POINTS_H_
#define BEVEL_ESTIMATION_TARGET_POINTS_H_

#include <list>
#include <memory>
#include <mutex>
#include <unordered_map>
#include <vector>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/point_cloud.h"
#include "datasets/nuscenes/windows.pb.h"
#include "estimation/estimation.pb.h"
#include "estimation/lidar_estimators.h"
#include "estimation/track.h"

namespace bevel::estimation {

class TargetPointSource {
 public:
  // Keeps the accumulated sweeps of the `cache_keyframes` most recently used keyframes
  // (windows of one track share 3 of their 4 keyframes). Thread-safe.
  TargetPointSource(const nuscenes::NuScenes& nusc, const LidarEstimatorConfig& config,
                    const std::string& reference_channel = "LIDAR_TOP",
                    size_t cache_keyframes = 32);

  // Points within the search radius (lidar_estimators.h) plus 1 m of each noisy box, per frame:
  // the keyframe sweep, and for the target frame also the earliest flow_sweeps sweeps (within
  // 8 m more: they saw a moving target further back).
  // Errors name the window and the point file.
  absl::StatusOr<std::vector<TargetPoints>> Gather(const nuscenes::Window& window,
                                                   const Track& noisy) const;

 private:
  // The keyframe sweep alone (the other frames of a window), or nsweeps of them (the target,
  // for the within-keyframe motion). Cached by (sample, nsweeps).
  absl::StatusOr<std::shared_ptr<const nuscenes::PointCloud>> Keyframe(int32_t sample,
                                                                       int nsweeps) const;

  const nuscenes::NuScenes& nusc_;
  LidarEstimatorConfig config_;
  std::string channel_;
  size_t capacity_;
  mutable std::mutex mu_;
  mutable std::list<int64_t> recency_;  // keys (sample * 1000 + nsweeps), most recent first
  mutable std::unordered_map<
      int64_t, std::pair<std::shared_ptr<const nuscenes::PointCloud>, std::list<int64_t>::iterator>>
      cache_;
};

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_TARGET_POINTS_H_
