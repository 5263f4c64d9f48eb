// Car-following traffic for the synthetic world (world.h): the intelligent driver model
// (Treiber et al.) with a jerk limit, a wish speed that wanders and drops for curves, and a
// guard that keeps footprints apart. Private to the :world library; MakeWorld builds the roads
// and plans, then runs this.
#ifndef BEVEL_DATASETS_SYNTHETIC_TRAFFIC_H_
#define BEVEL_DATASETS_SYNTHETIC_TRAFFIC_H_

#include <vector>

#include "base/geometry/box.h"
#include "datasets/synthetic/synthetic.pb.h"
#include "datasets/synthetic/world.h"

namespace bevel::synthetic {

// The left normal of a unit tangent.
inline Eigen::Vector2d LeftNormal(const Eigen::Vector2d& t) { return {-t.y(), t.x()}; }

// The footprint of a vehicle (or the ego, whose body is `centre_ahead` of its origin) at arc
// length `s` and `lateral` offset on `path`, turned by `extra_yaw` beyond the path's heading
// and `yaw_offset`, grown by `margin_m` on every side.
geometry::Box3d PathFootprint(const Path& path, double s, double lateral, double yaw_offset,
                              double extra_yaw, double length, double width, double centre_ahead,
                              double margin_m);

// What a driver wishes: the speed at t = 0, later targets, and how hard it brakes for them.
struct Plan {
  double v0 = 0;
  std::vector<Motion::Target> targets;
  double decel = 2.5;
};

// Runs every moving vehicle and the ego together from t = 0 to `duration_s` and writes their
// traces. Returns the number of emergency stops (steps at which the guard held a vehicle).
int SimulateTraffic(const TrafficConfig& c, double duration_s, const std::vector<Plan>& plans,
                    const Plan& ego_plan, Rng& rng, World* w);

}  // namespace bevel::synthetic

#endif  // BEVEL_DATASETS_SYNTHETIC_TRAFFIC_H_
