// One synthetic scene's world: roads (a curving main road with crossings) on rolling terrain, the
// ego's drive, 10-40 other vehicles (cars of four shapes, trucks, buses, motorcycles and
// bicycles with their riders, ClassMixConfig) that follow each other (the intelligent driver
// model, with jerk limits and slowing for curves), parked rows, pedestrians, and what stands
// beside the road: buildings, walls, poles, fences, vegetation and raised sidewalks. Everything
// is a deterministic function of (seed, scene index); positions are global, metres, and times
// are seconds from the scene's first sweep.
//
//   World world = MakeWorld(config, /*scene_index=*/3);
//   geometry::RigidTransform T_global_from_ego = world.ego.PoseAt(t_s);
//   for (const Vehicle& v : world.vehicles) Box3d box = v.BoxAt(t_s);
#ifndef BEVEL_DATASETS_SYNTHETIC_WORLD_H_
#define BEVEL_DATASETS_SYNTHETIC_WORLD_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "base/geometry/box.h"
#include "base/geometry/rigid_transform.h"
#include "datasets/synthetic/synthetic.pb.h"

namespace bevel::synthetic {

// Small, fast, portable PRNG (splitmix64): the same seed gives the same world on every
// platform, unlike std::normal_distribution, whose algorithm the standard leaves open.
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(seed) {}
  uint64_t Next();
  double Uniform(double lo = 0.0, double hi = 1.0);
  double Normal(double mean = 0.0, double std = 1.0);
  int UniformInt(int lo, int hi);  // inclusive
  bool Bernoulli(double p) { return Uniform() < p; }

 private:
  uint64_t state_;
};

// The ground's height: two long sinusoids whose slopes add up to at most the configured one
// (all zero: flat at z = 0).
struct Terrain {
  double amplitude[2] = {0, 0}, kx[2] = {0, 0}, ky[2] = {0, 0}, phase[2] = {0, 0};
  double Height(double x, double y) const;
  Eigen::Vector2d Gradient(double x, double y) const;
};

// Positions along a path on a 10 ms grid from t = 0 (the traffic simulation's output);
// extrapolated along the end slopes.
struct Trace {
  static constexpr double kStep = 0.01;
  std::vector<double> s, lateral;
  // The yaw beyond the path's heading that the simulation gave the footprint (a lane change's
  // turn): what the annotation's box shows, also while the vehicle stands mid-change.
  std::vector<double> extra_yaw;
  // A towed trailer's pose (global x, y and unwrapped yaw), which no path describes: where set,
  // it is the trace, and s, lateral and extra_yaw are empty.
  std::vector<double> x, y, yaw;
  bool empty() const { return s.empty() && x.empty(); }
  static double At(const std::vector<double>& x, double t_s);
};

// A dense polyline with arc length; extrapolated along its end tangents.
class Path {
 public:
  Path() = default;
  explicit Path(std::vector<Eigen::Vector2d> points);
  double length() const { return s_.back(); }
  Eigen::Vector2d PointAt(double s) const;
  Eigen::Vector2d TangentAt(double s) const;  // unit
  // Left normal offset (positive: to the left of the direction of travel).
  Path Offset(double left_m) const;
  Path Reversed() const;
  const std::vector<Eigen::Vector2d>& points() const { return p_; }
  // Smallest distance from `q` to the polyline.
  double DistanceTo(const Eigen::Vector2d& q) const;

 private:
  int SegmentAt(double s) const;
  std::vector<Eigen::Vector2d> p_;
  std::vector<double> s_;
};

// Arc length along a path over time: integrates a target-speed schedule under acceleration
// limits on a 10 ms grid, then interpolates.
class Motion {
 public:
  struct Target {
    double from_s;  // time the target starts
    double speed_mps;
  };
  Motion() = default;
  Motion(double v0_mps, std::vector<Target> targets, double accel_mps2, double decel_mps2,
         double duration_s);
  double DistanceAt(double t_s) const;
  double SpeedAt(double t_s) const;

 private:
  static constexpr double kStep = 0.01;
  std::vector<double> s_, v_;
};

// The annotated class of a rigid agent (CategoryOf), and what the LiDAR sees of it: the four
// car profiles are vehicle.car, the others their own kind's. Barriers and traffic cones are
// rigid agents that never move (road works, in the parking rows), so they live with the
// vehicles: the same boxes, shapes, annotations and no-overlap guarantee.
enum class VehicleKind {
  kCar,
  kTruck,
  kBus,
  kMotorcycle,
  kBicycle,
  kTrailer,
  kConstruction,
  kBarrier,
  kTrafficCone,
  kBendyBus  // either section of a bendy bus; the rear one is towed by the front
};
enum class Profile {
  kSedan,
  kSuv,
  kVan,
  kPickup,
  kTruck,
  kBus,
  kMotorcycle,
  kBicycle,
  kTrailer,
  kConstruction,
  kBarrier,
  kTrafficCone
};
const char* ProfileName(Profile p);
// nuScenes' category of a kind ("vehicle.bus.rigid", ...).
const char* CategoryOf(VehicleKind kind);
enum class Behaviour {
  kCruise,
  kAccelerate,
  kBrake,
  kStopAndGo,
  kLaneChange,
  kTurn,
  kOncoming,
  kCrossing,
  kParked
};
const char* BehaviourName(Behaviour b);

struct Vehicle {
  VehicleKind kind = VehicleKind::kCar;
  Profile profile = Profile::kSedan;
  Behaviour behaviour = Behaviour::kCruise;
  Eigen::Vector3d size_wlh_m{1.95, 4.6, 1.73};
  Path path;
  Motion motion;
  double start_s = 0;  // arc length at t = 0
  // Lateral offset from the path: from `lateral_from_m` to `lateral_to_m` over
  // [lane_change_start_s, + lane_change_duration_s] (a lane change), else constant.
  double lateral_from_m = 0, lateral_to_m = 0;
  double lane_change_start_s = 1e9, lane_change_duration_s = 4.0;
  double yaw_offset_rad = 0;  // parked cars stand a little askew
  double intensity = 30;      // paint reflectivity, 0..255
  // When set (car-following traffic), the arc length and lateral offset over time; `motion`,
  // `start_s` and the lane change then only describe what the driver wished.
  Trace trace;
  Terrain terrain;  // where the wheels stand
  // A motorcycle or bicycle in traffic carries its rider (inside its box, as nuScenes annotates
  // cycle.with_rider); a parked one stands alone.
  bool rider = false;
  // A trailer towed by vehicle `towed_by` (an index into World::vehicles, -1: not towed) hangs
  // on a hitch `hitch_behind_m` behind the tow's centre; its front is `drawbar_m` behind the
  // hitch and its axle `axle_m`. Its pose is the trace's x, y and yaw (TowedYaw).
  int towed_by = -1;
  double hitch_behind_m = 0, drawbar_m = 0, axle_m = 0;

  Eigen::Vector2d PositionAt(double t_s) const;
  double YawAt(double t_s) const;
  geometry::Box3d BoxAt(double t_s) const;       // the annotation box (centre at h / 2)
  Eigen::Vector2d VelocityAt(double t_s) const;  // exact derivative of PositionAt (numeric)
  bool parked() const { return behaviour == Behaviour::kParked; }
  bool two_wheeler() const {
    return kind == VehicleKind::kMotorcycle || kind == VehicleKind::kBicycle;
  }
  bool movable_object() const {
    return kind == VehicleKind::kBarrier || kind == VehicleKind::kTrafficCone;
  }
  // nuScenes' attribute at t: vehicle.moving, .stopped or .parked; a two-wheeler's
  // cycle.with_rider or cycle.without_rider; none ("") for a barrier or a cone.
  const char* AttributeAt(double t_s) const;
};

// The ego drives along its own lane; its frame's origin is on the ground, x forward.
struct Ego {
  Path path;
  Motion motion;
  double start_s = 0;
  Trace trace;  // as Vehicle::trace
  Terrain terrain;
  // The body around the ego frame's origin (the rear axle): nuScenes' Renault Zoe.
  static constexpr double kLength = 4.08, kWidth = 1.73, kHeight = 1.56, kCentreAhead = 1.3;
  double DistanceAt(double t_s) const;
  // On terrain the pose pitches and rolls with the ground.
  geometry::RigidTransform PoseAt(double t_s) const;
  // The body's box at t, ahead of the rear axle, turned with the pose's yaw.
  geometry::Box3d BoxAt(double t_s) const;
};

// Someone walking along a sidewalk, or standing or sitting on it (speed 0), annotated as
// human.pedestrian.adult with pedestrian.moving, pedestrian.standing or
// pedestrian.sitting_lying_down.
struct Pedestrian {
  Path path;
  double start_s = 0, speed_mps = 1.3;
  double sway_mps = 0.2, sway_period_s = 7, phase = 0;  // speeds vary a little
  Eigen::Vector3d size_wlh_m{0.6, 0.5, 1.75};
  Terrain terrain;
  double ground_offset_m = 0;           // the sidewalk's kerb height
  bool sitting = false;                 // on a bench or the kerb: lower, and never moving
  double DistanceAt(double t_s) const;  // arc length along the path
  geometry::Box3d BoxAt(double t_s) const;
  Eigen::Vector2d VelocityAt(double t_s) const;  // exact derivative of BoxAt's centre (numeric)
  bool standing() const { return speed_mps == 0 && !sitting; }
  const char* Attribute() const;
};

struct Structure {
  enum Type { kBuilding, kWall, kPole, kFence, kVegetation, kKerb } type = kBuilding;
  Eigen::Vector3d center_m = Eigen::Vector3d::Zero();  // z is half the height
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();    // along its own x, y, z
  double yaw_rad = 0;
  double intensity = 30;  // reflectivity * 100
};

struct World {
  std::string scene_name;
  double duration_s = 0;
  std::vector<Path> roads;  // centre lines: the main road, then its crossings
  Ego ego;
  std::vector<Vehicle> vehicles;
  std::vector<Structure> structures;
  std::vector<Pedestrian> pedestrians;
  Terrain terrain;
  // Steps at which the car-following guard had to stop a vehicle dead to avoid an overlap.
  int emergency_stops = 0;
};

// A towed trailer's yaw after its hitch moved from `hitch_from` to `hitch_to`: its axle,
// `axle_m` behind the hitch, moves only along the trailer's heading, so the yaw turns by the
// hitch's motion across that heading over the axle distance (integrated at the midpoint).
double TowedYaw(double yaw_rad, const Eigen::Vector2d& hitch_from, const Eigen::Vector2d& hitch_to,
                double axle_m);
// Where a trailer's hitch is on its tow at `tow_centre` heading `tow_yaw_rad`, and where the
// trailer's centre is when its hitch is at `hitch` and it heads `yaw_rad`.
Eigen::Vector2d HitchPoint(const Vehicle& trailer, const Eigen::Vector2d& tow_centre,
                           double tow_yaw_rad);
Eigen::Vector2d TrailerCentre(const Vehicle& trailer, const Eigen::Vector2d& hitch, double yaw_rad);

// Whether two footprints (oriented rectangles in the plane) overlap.
bool FootprintsOverlap(const geometry::Box3d& a, const geometry::Box3d& b);

// The world of scene `scene_index` (0-based) of a config.
World MakeWorld(const SyntheticConfig& config, int scene_index);

}  // namespace bevel::synthetic

#endif  // BEVEL_DATASETS_SYNTHETIC_WORLD_H_
