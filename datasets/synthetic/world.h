// One synthetic scene's world: roads (a curving main road with crossings), the ego's drive,
// 10-40 other vehicles with varied motion, and static structures that occlude. Everything is a
// deterministic function of (seed, scene index); positions are global, metres, on flat ground
// (z = 0), and times are seconds from the scene's first sweep.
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
#include "datasets/synthetic/synthetic.pb.h"
#include "perception/geometry/box.h"
#include "perception/geometry/rigid_transform.h"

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

enum class VehicleKind { kCar, kTruck };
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

  Eigen::Vector2d PositionAt(double t_s) const;
  double YawAt(double t_s) const;
  geometry::Box3d BoxAt(double t_s) const;       // the annotation box (centre at h / 2)
  Eigen::Vector2d VelocityAt(double t_s) const;  // exact derivative of PositionAt (numeric)
  bool parked() const { return behaviour == Behaviour::kParked; }
};

// The ego drives along its own lane; its frame's origin is on the ground, x forward.
struct Ego {
  Path path;
  Motion motion;
  double start_s = 0;
  geometry::RigidTransform PoseAt(double t_s) const;
};

struct Structure {
  enum Type { kBuilding, kWall, kPole } type = kBuilding;
  Eigen::Vector3d center_m;  // z is half the height
  Eigen::Vector3d size_m;    // along its own x, y, z
  double yaw_rad = 0;
  double intensity = 30;
};

struct World {
  std::string scene_name;
  double duration_s = 0;
  std::vector<Path> roads;  // centre lines: the main road, then its crossings
  Ego ego;
  std::vector<Vehicle> vehicles;
  std::vector<Structure> structures;
};

// The world of scene `scene_index` (0-based) of a config.
World MakeWorld(const SyntheticConfig& config, int scene_index);

}  // namespace bevel::synthetic

#endif  // BEVEL_DATASETS_SYNTHETIC_WORLD_H_
