#include "datasets/synthetic/world.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

#include "datasets/synthetic/presets.h"
#include "gtest/gtest.h"

namespace bevel::synthetic {
namespace {

// The ego's footprint at t (its body is ahead of the rear axle, the frame's origin).
geometry::Box3d EgoBox(const World& w, double t) {
  const geometry::RigidTransform pose = w.ego.PoseAt(t);
  const double yaw = geometry::YawOf(pose.rotation());
  geometry::Box3d box;
  box.center_m =
      pose.translation() + Ego::kCentreAhead * Eigen::Vector3d(std::cos(yaw), std::sin(yaw), 0);
  box.size_wlh_m = {Ego::kWidth, Ego::kLength, Ego::kHeight};
  box.rotation = geometry::QuaternionFromYaw(yaw);
  return box;
}

// The ego's footprint and the vehicles' at t.
std::vector<geometry::Box3d> EgoAndVehicleBoxes(const World& w, double t) {
  std::vector<geometry::Box3d> boxes{EgoBox(w, t)};
  for (const Vehicle& v : w.vehicles) boxes.push_back(v.BoxAt(t));
  return boxes;
}

// Overlapping pairs of footprints (the vehicles' and the ego's) every 10 ms of a world, so at
// every sweep whatever its timestamp's jitter.
int Overlaps(const World& w, double step_s = 0.01) {
  int overlaps = 0;
  for (double t = 0; t <= w.duration_s + 0.6; t += step_s) {
    const std::vector<geometry::Box3d> boxes = EgoAndVehicleBoxes(w, t);
    for (size_t i = 0; i < boxes.size(); ++i) {
      for (size_t j = i + 1; j < boxes.size(); ++j)
        overlaps += FootprintsOverlap(boxes[i], boxes[j]);
    }
  }
  return overlaps;
}

// The mini preset's ten worlds with the bench's share of buses and cycles.
SyntheticConfig MiniWithEveryClass() {
  SyntheticConfig config = *PresetConfig("mini", 1);
  *config.mutable_classes() = PresetConfig("bench", 1)->classes();
  return config;
}

TEST(WorldTest, NoTwoVehiclesOverlapAtAnySweep) {
  // Every sweep, every pair (the ego, buses and cycles included).
  const SyntheticConfig config = MiniWithEveryClass();
  int stops = 0, steps = 0;
  for (int scene = 0; scene < config.num_scenes(); ++scene) {
    const World w = MakeWorld(config, scene);
    EXPECT_EQ(Overlaps(w), 0) << w.scene_name;
    stops += w.emergency_stops;
    steps += static_cast<int>(w.vehicles.size() * (w.duration_s + 3) / Trace::kStep);
  }
  // The guard is a last resort: car-following itself keeps the gaps.
  EXPECT_LT(stops, 0.002 * steps) << stops << " emergency stops in " << steps << " steps";
  std::printf("%d emergency stops in %d vehicle steps\n", stops, steps);
}

// Pedestrians' discs (the circle around their footprint) that overlap a vehicle's or the ego's
// footprint, every `step_s` of a world: the disc as a square of its diameter, turned with the
// vehicle, so that the test is FootprintsOverlap's (conservative by the square's corners).
int PedestrianOverlaps(const World& w, double step_s) {
  int overlaps = 0;
  for (double t = 0; t <= w.duration_s + 0.6; t += step_s) {
    const std::vector<geometry::Box3d> boxes = EgoAndVehicleBoxes(w, t);
    for (const Pedestrian& p : w.pedestrians) {
      geometry::Box3d disc = p.BoxAt(t);
      const double d = std::hypot(disc.size_wlh_m[0], disc.size_wlh_m[1]);
      for (const geometry::Box3d& b : boxes) {
        disc.size_wlh_m = {d, d, disc.size_wlh_m[2]};
        disc.rotation = b.rotation;
        overlaps += FootprintsOverlap(disc, b);
      }
    }
  }
  return overlaps;
}

TEST(WorldTest, NoPedestrianWalksThroughAVehicle) {
  const SyntheticConfig config = MiniWithEveryClass();
  int pedestrians = 0, standing = 0;
  for (int scene = 0; scene < config.num_scenes(); ++scene) {
    const World w = MakeWorld(config, scene);
    EXPECT_EQ(PedestrianOverlaps(w, 0.05), 0) << w.scene_name;
    pedestrians += static_cast<int>(w.pedestrians.size());
    for (const Pedestrian& p : w.pedestrians) standing += p.standing();
  }
  // The check can fail: a pedestrian moved onto a parked car's spot overlaps it.
  World w = MakeWorld(config, 0);
  ASSERT_FALSE(w.pedestrians.empty());
  const Vehicle* parked = nullptr;
  for (const Vehicle& v : w.vehicles) {
    if (v.parked()) parked = &v;
  }
  ASSERT_NE(parked, nullptr);
  Pedestrian& p = w.pedestrians[0];
  p.path = Path({parked->BoxAt(0).center_m.head<2>(),
                 parked->BoxAt(0).center_m.head<2>() + Eigen::Vector2d(1, 0)});
  p.start_s = 0;
  p.speed_mps = 0;
  p.sway_mps = 0;
  EXPECT_GT(PedestrianOverlaps(w, 0.5), 0);
  EXPECT_GT(pedestrians, 100);
  EXPECT_GT(standing, 0.05 * pedestrians);
  EXPECT_LT(standing, 0.3 * pedestrians);
}

TEST(WorldTest, EveryClassHasItsSizeSpeedAndRider) {
  // Sizes near nuScenes' class means, city speeds for a bus, a cyclist's for a bicycle at the
  // outer lane's kerb side, a rider on every moving cycle and none on a parked one.
  const SyntheticConfig config = MiniWithEveryClass();
  std::map<VehicleKind, int> moving, parked;
  for (int scene = 0; scene < config.num_scenes(); ++scene) {
    const World w = MakeWorld(config, scene);
    for (const Vehicle& v : w.vehicles) {
      ++(v.parked() ? parked : moving)[v.kind];
      const double width = v.size_wlh_m.x(), length = v.size_wlh_m.y(), h = v.size_wlh_m.z();
      double top_speed = 0;
      for (double t = 0; t <= w.duration_s; t += 0.5) {
        top_speed = std::max(top_speed, v.VelocityAt(t).norm());
      }
      EXPECT_EQ(v.rider, v.two_wheeler() && !v.parked());
      switch (v.kind) {
        case VehicleKind::kBus:
          EXPECT_TRUE(length >= 9 && length <= 13.5 && width >= 2.6 && h >= 3) << length;
          EXPECT_LE(top_speed, 15 * 1.15);  // a wish speed wanders by up to 12 %
          EXPECT_NE(v.behaviour, Behaviour::kLaneChange);
          break;
        case VehicleKind::kMotorcycle:
          EXPECT_TRUE(length >= 1.7 && length <= 2.5 && width <= 1.0) << length;
          EXPECT_GT(h, v.rider ? 1.34 : 0.99);
          EXPECT_LT(h, v.rider ? 1.81 : 1.41);
          break;
        case VehicleKind::kBicycle:
          EXPECT_TRUE(length >= 1.5 && length <= 2.0 && width <= 0.8) << length;
          EXPECT_GT(h, v.rider ? 1.49 : 0.89);
          EXPECT_LT(h, v.rider ? 1.96 : 1.21);
          EXPECT_LE(top_speed, 8 * 1.15);
          if (v.behaviour != Behaviour::kCrossing && v.behaviour != Behaviour::kTurn &&
              !v.parked()) {
            EXPECT_NEAR(std::abs(v.lateral_from_m), 6.25, 1e-9);
            EXPECT_EQ(v.lateral_to_m, v.lateral_from_m);  // no lane change
          }
          break;
        default:
          break;
      }
    }
  }
  for (VehicleKind kind : {VehicleKind::kBus, VehicleKind::kMotorcycle, VehicleKind::kBicycle}) {
    EXPECT_GE(moving[kind], 10) << CategoryOf(kind);
  }
  EXPECT_EQ(parked[VehicleKind::kBus], 0);
  EXPECT_GE(parked[VehicleKind::kMotorcycle] + parked[VehicleKind::kBicycle], 5);
  // With every share 0, the world has cars and trucks alone.
  SyntheticConfig none = config;
  none.mutable_classes()->set_bus_fraction(0);
  none.mutable_classes()->set_motorcycle_fraction(0);
  none.mutable_classes()->set_bicycle_fraction(0);
  none.mutable_classes()->set_parked_two_wheeler_fraction(0);
  for (const Vehicle& v : MakeWorld(none, 0).vehicles) {
    EXPECT_TRUE(v.kind == VehicleKind::kCar || v.kind == VehicleKind::kTruck);
  }
}

TEST(WorldTest, WithoutCarFollowingVehiclesDriveThroughEachOther) {
  // The check above can fail: blind to each other, the same worlds' vehicles do overlap.
  SyntheticConfig config = *PresetConfig("mini", 1);
  config.mutable_traffic()->set_car_following(false);
  int overlaps = 0;
  for (int scene = 0; scene < config.num_scenes(); ++scene) {
    overlaps += Overlaps(MakeWorld(config, scene), 0.05);
  }
  EXPECT_GT(overlaps, 0);
}

TEST(WorldTest, DriversBrakeAndAccelerateWithinHumanLimitsAndNobodyHoldsOneSpeed) {
  const SyntheticConfig config = *PresetConfig("mini", 1);
  const TrafficConfig& c = config.traffic();
  int moving = 0, steady = 0, over_limit = 0, samples = 0;
  double hardest_brake = 0;
  for (int scene = 0; scene < config.num_scenes(); ++scene) {
    const World w = MakeWorld(config, scene);
    for (const Vehicle& v : w.vehicles) {
      if (v.parked()) continue;
      ASSERT_FALSE(v.trace.empty());
      // Speeds along the path, 0.1 s apart.
      std::vector<double> speed;
      for (double t = 0; t + 0.1 <= w.duration_s; t += 0.1) {
        speed.push_back((Trace::At(v.trace.s, t + 0.1) - Trace::At(v.trace.s, t)) / 0.1);
      }
      double lo = 1e9, hi = -1e9, mean = 0;
      for (double s : speed) {
        lo = std::min(lo, s);
        hi = std::max(hi, s);
        mean += s / speed.size();
      }
      if (mean < 0.5) continue;
      ++moving;
      steady += hi - lo < 0.05 * mean;  // within 5 % the whole scene
      for (size_t k = 1; k < speed.size(); ++k) {
        const double a = (speed[k] - speed[k - 1]) / 0.1;
        ++samples;
        over_limit += a < -c.max_decel_mps2() - 0.5 || a > 3.0;
        hardest_brake = std::min(hardest_brake, a);
      }
    }
  }
  ASSERT_GT(moving, 50);
  EXPECT_LT(steady, 0.1 * moving) << steady << " of " << moving << " hold one speed";
  // Only the guard's rare emergency stops exceed what drivers do.
  EXPECT_LT(over_limit, 0.001 * samples);
  std::printf("%d moving vehicles, %d at one speed; hardest braking %.1f m/s^2\n", moving, steady,
              hardest_brake);
}

TEST(WorldTest, TerrainSlopesAreBoundedAndTheEgoRidesOnThem) {
  const SyntheticConfig config = *PresetConfig("mini", 1);
  const World w = MakeWorld(config, 0);
  double steepest = 0, highest = 0;
  for (double t = 0; t <= w.duration_s; t += 0.5) {
    const geometry::RigidTransform pose = w.ego.PoseAt(t);
    const Eigen::Vector3d p = pose.translation();
    EXPECT_NEAR(p.z(), w.terrain.Height(p.x(), p.y()), 1e-9);
    steepest = std::max(steepest, w.terrain.Gradient(p.x(), p.y()).norm());
    highest = std::max(highest, std::abs(p.z()));
    // The body's up axis is the ground's normal.
    const Eigen::Vector2d g = w.terrain.Gradient(p.x(), p.y());
    EXPECT_NEAR(pose.rotation().col(2).dot(Eigen::Vector3d(-g.x(), -g.y(), 1).normalized()), 1,
                1e-9);
  }
  EXPECT_LE(steepest, config.surroundings().max_slope() + 1e-9);
  EXPECT_GT(highest, 0.05);  // not flat
}

}  // namespace
}  // namespace bevel::synthetic
