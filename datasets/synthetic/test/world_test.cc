#include "datasets/synthetic/world.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <string>

#include "datasets/synthetic/presets.h"
#include "gtest/gtest.h"

namespace bevel::synthetic {
namespace {

// The ego's footprint and the vehicles' at t.
std::vector<geometry::Box3d> EgoAndVehicleBoxes(const World& w, double t) {
  std::vector<geometry::Box3d> boxes{w.ego.BoxAt(t)};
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
// The first overlap's vehicle, its category and the time go to `first` (the ego is "ego").
int PedestrianOverlaps(const World& w, double step_s, std::string* first = nullptr) {
  int overlaps = 0;
  for (double t = 0; t <= w.duration_s + 0.6; t += step_s) {
    const std::vector<geometry::Box3d> boxes = EgoAndVehicleBoxes(w, t);
    for (const Pedestrian& p : w.pedestrians) {
      geometry::Box3d disc = p.BoxAt(t);
      const double d = std::hypot(disc.size_wlh_m[0], disc.size_wlh_m[1]);
      for (size_t i = 0; i < boxes.size(); ++i) {
        disc.size_wlh_m = {d, d, disc.size_wlh_m[2]};
        disc.rotation = boxes[i].rotation;
        const bool overlap = FootprintsOverlap(disc, boxes[i]);
        if (overlap && overlaps == 0 && first != nullptr) {
          const Vehicle* v = i == 0 ? nullptr : &w.vehicles[i - 1];
          *first = v == nullptr ? "ego"
                                : std::string(CategoryOf(v->kind)) + " " +
                                      BehaviourName(v->behaviour) + " at t " + std::to_string(t);
        }
        overlaps += overlap;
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
    std::string first;
    EXPECT_EQ(PedestrianOverlaps(w, 0.05, &first), 0) << w.scene_name << ": " << first;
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
  SyntheticConfig config = MiniWithEveryClass();
  config.mutable_classes()->set_bendy_bus_fraction(0.5);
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
        case VehicleKind::kTrailer:
          EXPECT_TRUE(width >= 2.4 && width <= 3.0 && h >= 2.8) << width;
          // Towed: a centre-axle trailer; parked: nuScenes' mean of 12 m, semi-trailers too.
          if (v.towed_by >= 0) {
            EXPECT_TRUE(length >= 5.5 && length <= 9.5) << length;
            EXPECT_EQ(w.vehicles[v.towed_by].kind, VehicleKind::kTruck);
          } else {
            EXPECT_TRUE(v.parked() && length >= 7 && length <= 14.5) << length;
          }
          break;
        case VehicleKind::kBendyBus:
          // Two sections, each annotated: the front 10-12 m, the rear 5.5-7.5 m towed by it.
          EXPECT_TRUE(width >= 2.6 && h >= 3) << width;
          if (v.towed_by >= 0) {
            EXPECT_EQ(w.vehicles[v.towed_by].kind, VehicleKind::kBendyBus);
            EXPECT_TRUE(length >= 5.5 && length <= 7.5) << length;
          } else {
            EXPECT_TRUE(length >= 10 && length <= 12) << length;
          }
          EXPECT_NE(v.behaviour, Behaviour::kLaneChange);
          EXPECT_LE(top_speed, 15 * 1.15);
          break;
        case VehicleKind::kConstruction:
          EXPECT_TRUE(length >= 4.5 && length <= 8.5 && width >= 2.3 && h >= 2.5) << length;
          EXPECT_LE(top_speed, 6 * 1.15);
          EXPECT_NE(v.behaviour, Behaviour::kLaneChange);
          break;
        case VehicleKind::kBarrier:
        case VehicleKind::kTrafficCone:
          EXPECT_TRUE(v.parked() && v.movable_object());
          EXPECT_EQ(top_speed, 0);
          EXPECT_STREQ(v.AttributeAt(0), "");
          if (v.kind == VehicleKind::kBarrier) {
            // Across its own heading, as nuScenes annotates barriers: long side along the road.
            EXPECT_GT(width, 3 * length);
            EXPECT_NEAR(std::abs(v.yaw_offset_rad), 0.5 * M_PI, 1e-9);
          } else {
            EXPECT_TRUE(width <= 0.5 && length <= 0.5 && h >= 0.7 && h <= 1.25) << h;
          }
          break;
        default:
          break;
      }
    }
  }
  for (VehicleKind kind :
       {VehicleKind::kBus, VehicleKind::kMotorcycle, VehicleKind::kBicycle, VehicleKind::kTrailer,
        VehicleKind::kConstruction, VehicleKind::kBendyBus}) {
    EXPECT_GE(moving[kind], 3) << CategoryOf(kind);
  }
  EXPECT_GE(
      moving[VehicleKind::kBus] + moving[VehicleKind::kMotorcycle] + moving[VehicleKind::kBicycle],
      30);
  EXPECT_GE(parked[VehicleKind::kBarrier], 3);
  EXPECT_GE(parked[VehicleKind::kTrafficCone], 10);
  EXPECT_EQ(parked[VehicleKind::kBus], 0);
  EXPECT_GE(parked[VehicleKind::kMotorcycle] + parked[VehicleKind::kBicycle], 5);
  // With every share 0, the world has cars and trucks alone.
  SyntheticConfig none = config;
  none.mutable_classes()->set_bus_fraction(0);
  none.mutable_classes()->set_motorcycle_fraction(0);
  none.mutable_classes()->set_bicycle_fraction(0);
  none.mutable_classes()->set_parked_two_wheeler_fraction(0);
  none.mutable_classes()->set_construction_fraction(0);
  none.mutable_classes()->set_trailer_fraction(0);
  none.mutable_classes()->set_parked_trailer_fraction(0);
  none.mutable_classes()->set_work_zone_fraction(0);
  none.mutable_classes()->set_bendy_bus_fraction(0);
  for (const Vehicle& v : MakeWorld(none, 0).vehicles) {
    EXPECT_TRUE(v.kind == VehicleKind::kCar || v.kind == VehicleKind::kTruck);
  }
}

Eigen::Vector2d Heading(double yaw) { return {std::cos(yaw), std::sin(yaw)}; }

// Trailers and bendy buses' rear sections alike, in worlds with bendy buses too.
TEST(WorldTest, ATowedTrailerBendsAgainstItsTruckAndItsBoxMovesAsItsHitchPullsIt) {
  SyntheticConfig config = MiniWithEveryClass();
  config.mutable_classes()->set_bendy_bus_fraction(0.5);
  int trailers = 0, bendy = 0;
  double most_bent = 0, worst_rigid_slip = 0;
  for (int scene = 0; scene < config.num_scenes(); ++scene) {
    const World w = MakeWorld(config, scene);
    EXPECT_EQ(Overlaps(w, 0.05), 0) << w.scene_name;  // sections and trailers included
    for (const Vehicle& v : w.vehicles) {
      if (v.towed_by < 0) continue;
      ++trailers;
      bendy += v.kind == VehicleKind::kBendyBus;
      const Vehicle& truck = w.vehicles[v.towed_by];
      auto hitch = [&](double at) {
        const geometry::Box3d b = truck.BoxAt(at);
        return Eigen::Vector2d(b.center_m.head<2>() - v.hitch_behind_m * Heading(b.yaw_rad()));
      };
      // At the simulation's steps (every 10th), where the trace holds the pose; between them
      // it interpolates linearly.
      constexpr double h = 0.05;
      for (double t = 0.1; t + h <= w.duration_s; t += 0.1) {
        const geometry::Box3d box = v.BoxAt(t);
        const double yaw = box.yaw_rad();
        const Eigen::Vector2d e = Heading(yaw), n(-e.y(), e.x());
        // The drawbar holds the trailer's front `drawbar_m` behind the hitch, along its heading.
        const Eigen::Vector2d front = box.center_m.head<2>() + 0.5 * v.size_wlh_m.y() * e;
        EXPECT_LT((hitch(t) - front - v.drawbar_m * e).norm(), 1e-6) << w.scene_name << " t " << t;
        // No side slip: the axle moves along the trailer's heading.
        auto axle = [&](double at) {
          return Eigen::Vector2d(hitch(at) - v.axle_m * Heading(v.YawAt(at)));
        };
        const Eigen::Vector2d axle_velocity = (axle(t + h) - axle(t - h)) / (2 * h);
        EXPECT_LT(std::abs(axle_velocity.dot(n)), 0.02 + 0.02 * axle_velocity.norm())
            << w.scene_name << " t " << t;
        // A trailer bolted rigidly to its truck would slip sideways on a curve.
        const Eigen::Vector2d rigid_n(-std::sin(truck.YawAt(t)), std::cos(truck.YawAt(t)));
        worst_rigid_slip = std::max(worst_rigid_slip, std::abs(axle_velocity.dot(rigid_n)));
        most_bent = std::max(most_bent, std::abs(geometry::WrapToPi(yaw - truck.YawAt(t))));
        // The annotated velocity within the next step is the rigid body's: the hitch's, less
        // the turn about it (differences across the step: within it the trace is linear).
        const double t0 = t + 1e-6, t1 = t + Trace::kStep - 1e-6, mid = 0.5 * (t0 + t1);
        const double yaw_rate = geometry::WrapToPi(v.YawAt(t1) - v.YawAt(t0)) / (t1 - t0);
        const Eigen::Vector2d n_mid(-std::sin(v.YawAt(mid)), std::cos(v.YawAt(mid)));
        const Eigen::Vector2d expected = (hitch(t1) - hitch(t0)) / (t1 - t0) -
                                         (v.drawbar_m + 0.5 * v.size_wlh_m.y()) * yaw_rate * n_mid;
        EXPECT_LT((v.VelocityAt(mid) - expected).norm(), 0.01) << w.scene_name << " t " << t;
      }
    }
  }
  EXPECT_GE(trailers - bendy, 3);
  EXPECT_GE(bendy, 3);
  EXPECT_GT(most_bent, 0.05);  // trailers yaw against their trucks on curves
  EXPECT_LT(most_bent, 0.8);
  EXPECT_GT(worst_rigid_slip, 0.1);
  std::printf("%d trailers, %d of them bendy buses' rear sections, most bent %.2f rad\n", trailers,
              bendy, most_bent);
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
      if (v.parked() || v.towed_by >= 0) continue;  // a trailer has no driver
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
