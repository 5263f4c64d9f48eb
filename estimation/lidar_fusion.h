// The point-based estimator a practitioner would build (lidar_fused), and every point-based
// estimator by name. lidar_fused refits each keyframe's box with one size for the whole track,
// measures the motion within every keyframe's sweeps (SweepFlowOfFrame), and fuses both in
// one Kalman filter: the refitted centres as position measurements, the sweep flows as
// velocity measurements at their own times, each flow gated against the centres' smoothed
// velocity by both uncertainties. The heading variant keeps the fused velocity's component
// along the refitted heading. Inputs as in lidar_estimators.h: never ground truth. Registered
// (estimation/estimator_registry.h) as lidar_fused and lidar_fused_heading.
//
//   const FusedParts parts = ComputeFusedParts(lidar, estimators, noisy, points);  // the ICPs
//   Estimate e = FuseParts(lidar, parts, /*along_heading=*/false);          // cheap
#ifndef BEVEL_ESTIMATION_LIDAR_FUSION_H_
#define BEVEL_ESTIMATION_LIDAR_FUSION_H_

#include <vector>

#include "Eigen/Core"
#include "estimation/estimation.pb.h"
#include "estimation/lidar_estimators.h"
#include "estimation/track.h"

namespace bevel::estimation {

// What lidar_fused measures in a window, before its knobs (fused_*) are applied: computed once
// when those knobs are tuned.
struct FusedParts {
  std::vector<int64_t> timestamp_us;  // the keyframes'
  std::vector<BoxFit> fits;           // per keyframe, with the track's one size
  std::vector<SweepFlow> flows;       // per keyframe
  double length_m = 0, width_m = 0;   // the track's size
  double initial_velocity_var = 100;  // EstimatorConfig's, for the filter's start
};

FusedParts ComputeFusedParts(const LidarEstimatorConfig& config, const EstimatorConfig& estimators,
                             const Track& noisy, const std::vector<TargetPoints>& points);

// The fused velocity at keyframe `target` (-1: the final one, where the filter's state is its
// smoothed state; before it, an offline window's target, the smoothed state) from `parts` under
// config's fused_* knobs, with the covariance of it (NaN along the heading, where it would be
// singular). Flags: the fits' union; kFallback when neither a fit nor a flow came from the
// points; kRegistrationFailed when every flow failed or was gated out.
Estimate FuseParts(const LidarEstimatorConfig& config, const FusedParts& parts, bool along_heading,
                   int target = -1);

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_LIDAR_FUSION_H_
