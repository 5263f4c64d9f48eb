// Standing tracks told from their whole trajectory (offline: every box of the track known), as
// 3DAL's static/dynamic split does before refining: a track whose boxes stay put is standing,
// its velocity 0 at every box. A track is static when
//  - the means of its first and of its last `end_boxes` centres are less than
//    max_displacement_m apart (a parked car's centres scatter by the detector's noise; a moving
//    one's drift), and
//  - no centre lies max_spread_m or more from the median centre (a car that leaves and comes back
//    is not standing);
// dynamic otherwise. Tracks of fewer than min_boxes boxes (and of one) are undecided: too short
// to tell a slow car from noise, they keep the refined velocity.
//
//   const MotionState s = ClassifyTrack(centres_xy_m, StaticTrackConfig());
#ifndef BEVEL_ESTIMATION_STATIC_TRACKS_H_
#define BEVEL_ESTIMATION_STATIC_TRACKS_H_

#include <string>
#include <vector>

#include "Eigen/Core"

namespace bevel::estimation {

struct StaticTrackConfig {
  int min_boxes = 4;
  int end_boxes = 3;
  double max_displacement_m = 1.0;
  double max_spread_m = 1.5;
};

enum class MotionState { kUndecided, kStatic, kDynamic };
// "undecided", "static", "dynamic".
const char* MotionStateName(MotionState state);

// The track's state from its boxes' planar centres (any fixed frame, m), in time order.
MotionState ClassifyTrack(const std::vector<Eigen::Vector2d>& centres_m,
                          const StaticTrackConfig& config);

// The nuScenes attribute of a devkit class's object in that state: static, vehicle.parked for
// the vehicles, pedestrian.standing, cycle.without_rider for bicycles and motorcycles; dynamic,
// vehicle.moving, pedestrian.moving, cycle.with_rider. "" when undecided and for the classes
// without attributes (barrier, traffic_cone).
std::string AttributeOfState(const std::string& detection_name, MotionState state);

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_STATIC_TRACKS_H_
