#include "datasets/synthetic/lidar_sim.h"

#include <cmath>

#include "gtest/gtest.h"

namespace bevel::synthetic {
namespace {

using geometry::RigidTransform;

// A straight road along +x, the ego standing at the origin, nothing else unless added.
World EmptyWorld() {
  World w;
  w.duration_s = 1;
  std::vector<Eigen::Vector2d> pts;
  for (int x = -150; x <= 150; ++x) pts.emplace_back(x, 0);
  w.roads.emplace_back(pts);
  w.ego.path = w.roads[0];
  w.ego.start_s = 150;
  w.ego.motion = Motion(0, {}, 1, 1, 1);
  return w;
}

Vehicle ParkedCar(const World& w, double x, double y, double yaw) {
  Vehicle v;
  v.behaviour = Behaviour::kParked;
  v.path = w.roads[0];
  v.start_s = 150 + x;
  v.lateral_from_m = v.lateral_to_m = y;
  v.yaw_offset_rad = yaw;
  v.motion = Motion(0, {}, 1, 1, 1);
  v.size_wlh_m = {2.0, 4.6, 1.7};
  return v;
}

LidarConfig ExactLidar() {
  LidarConfig c;
  c.set_range_noise_std_m(0);
  c.set_dropout_near(0);
  c.set_dropout_far(0);
  c.set_dropout_dark(0);
  c.set_mixed_return_probability(0);
  c.set_write_no_returns(false);
  c.set_ego_body(false);
  return c;
}

RigidTransform Lidar() {
  return RigidTransform::FromNuScenes({0.943713, 0.0, 1.84023},
                                      geometry::QuaternionFromYaw(-M_PI / 2));
}

// Points of `sweep` in the global frame (the ego stands still at the origin).
std::vector<Eigen::Vector3d> GlobalPoints(const LidarSweep& sweep) {
  std::vector<Eigen::Vector3d> out;
  const RigidTransform T = Lidar();
  for (size_t i = 0; i + 4 < sweep.points.size(); i += 5) {
    out.push_back(T * Eigen::Vector3d(sweep.points[i], sweep.points[i + 1], sweep.points[i + 2]));
  }
  return out;
}

TEST(RaycasterTest, GroundAtTheRightRange) {
  World w = EmptyWorld();
  Raycaster caster(w);
  const Eigen::Vector3d origin(0, 0, 2);
  const RayHit down = caster.Cast(origin, Eigen::Vector3d(1, 0, -1).normalized(), 80);
  EXPECT_EQ(down.object, RayHit::kGround);
  EXPECT_NEAR(down.range_m, 2 * std::sqrt(2.0), 1e-9);
  EXPECT_EQ(caster.Cast(origin, Eigen::Vector3d(1, 0, 0.1).normalized(), 80).object,
            RayHit::kNothing);
  // Ground beyond the maximum range is no return.
  EXPECT_EQ(caster.Cast(origin, Eigen::Vector3d(1, 0, -0.01).normalized(), 80).object,
            RayHit::kNothing);
}

TEST(RaycasterTest, BoxEntryDistance) {
  World w = EmptyWorld();
  Structure wall;
  wall.center_m = {20, 0, 2};
  wall.size_m = {1, 10, 4};
  w.structures.push_back(wall);
  Raycaster caster(w);
  const RayHit hit = caster.Cast({0, 0, 1}, {1, 0, 0}, 80);
  EXPECT_EQ(hit.object, RayHit::kStatic);
  EXPECT_NEAR(hit.range_m, 19.5, 1e-9);
  // Passing beside it.
  EXPECT_EQ(caster.Cast({0, 6, 1}, {1, 0, 0}, 80).object, RayHit::kNothing);
  // Over it.
  EXPECT_EQ(caster.Cast({0, 0, 5}, {1, 0, 0}, 80).object, RayHit::kNothing);
}

TEST(LidarSimTest, CarShowsOnlyTheFacesThatLookAtTheSensor) {
  World w = EmptyWorld();
  w.vehicles.push_back(ParkedCar(w, 12, 0, 0));  // 12 m ahead, facing away: we see its back
  Raycaster caster(w);
  Rng rng(1);
  const LidarSweep sweep = SimulateSweep(w, ExactLidar(), Lidar(), 0.5, &caster, &rng);
  ASSERT_EQ(sweep.points_per_vehicle.size(), 1u);
  EXPECT_GT(sweep.points_per_vehicle[0], 50);
  const Vehicle& car = w.vehicles[0];
  const geometry::Box3d box = car.BoxAt(0.5);
  const double hl = 0.5 * box.size_wlh_m[1], hw = 0.5 * box.size_wlh_m[0];
  int on_car = 0, on_back = 0, on_top = 0, on_mirrors = 0;
  for (const Eigen::Vector3d& p : GlobalPoints(sweep)) {
    const Eigen::Vector3d q = p - Eigen::Vector3d(12, 0, 0);  // car frame (yaw 0)
    // The box, and the mirrors that stand 0.12 m out of it.
    if (std::abs(q.x()) > hl + 1e-3 || std::abs(q.y()) > hw + 0.13 || q.z() < 0.05) continue;
    ++on_car;
    // Never the front face (it faces away); the sides only where a mirror stands out (the
    // sensor is between the sides).
    EXPECT_LT(q.x(), hl - 1e-3) << q.transpose();
    if (std::abs(q.y()) >= hw - 1e-3) {
      ++on_mirrors;
      EXPECT_GT(q.z(), 0.4) << "a side point below the mirrors: " << q.transpose();
      continue;
    }
    on_back += q.x() < -hl + 1e-3;
    on_top += q.z() > 0.5 * box.size_wlh_m[2] && q.x() > -hl + 0.05;
  }
  EXPECT_EQ(on_car, sweep.points_per_vehicle[0]);
  EXPECT_GT(on_back, 10);
  EXPECT_GT(on_top, 0);      // roof, boot and bonnet, seen at grazing angles from 1.84 m
  EXPECT_GT(on_mirrors, 0);  // a car's points are not its box
}

TEST(LidarSimTest, OccludedCarGetsNoPointsAndLowVisibility) {
  World w = EmptyWorld();
  Structure building;
  building.center_m = {20, 0, 5};
  building.size_m = {6, 12, 10};
  w.structures.push_back(building);
  w.vehicles.push_back(ParkedCar(w, 35, 0, 0));   // behind the building
  w.vehicles.push_back(ParkedCar(w, -15, 0, 0));  // in the open, behind the ego
  Raycaster caster(w);
  Rng rng(1);
  const LidarSweep sweep = SimulateSweep(w, ExactLidar(), Lidar(), 0.5, &caster, &rng);
  EXPECT_EQ(sweep.points_per_vehicle[0], 0);
  EXPECT_GT(sweep.points_per_vehicle[1], 50);
  const Eigen::Vector3d viewpoint = Lidar().translation();
  EXPECT_EQ(VisibilityLevel(caster, w.vehicles[0].BoxAt(0.5), 0, viewpoint), 1);
  EXPECT_EQ(VisibilityLevel(caster, w.vehicles[1].BoxAt(0.5), 1, viewpoint), 4);
}

TEST(LidarSimTest, SweepLooksLikeLidarTop) {
  World w = EmptyWorld();
  Raycaster caster(w);
  Rng rng(1);
  const LidarConfig config;  // the defaults: every firing written, the ego's body in the way
  const LidarSweep sweep = SimulateSweep(w, config, Lidar(), 0.5, &caster, &rng);
  const size_t n = sweep.points.size() / 5;
  ASSERT_EQ(n, 32u * config.azimuth_steps());
  int rings[32] = {0}, ground[32] = {0}, body = 0;
  for (size_t i = 0; i < n; ++i) {
    const float* p = &sweep.points[5 * i];
    EXPECT_GE(p[3], 0);
    EXPECT_LE(p[3], 255);
    EXPECT_EQ(p[3], std::round(p[3]));
    ASSERT_GE(p[4], 0);
    ASSERT_LT(p[4], 32);
    ++rings[static_cast<int>(p[4])];
    const double range = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    if (range == 0) continue;  // no return
    if (std::abs(p[2] + 1.84023) > 0.2) {
      // Empty world: what is not ground is the ego's roof and bonnet (and mixed returns at
      // their edges, between them and the ground), all within 5.5 m.
      ++body;
      EXPECT_LT(range, 5.5);
      continue;
    }
    ++ground[static_cast<int>(p[4])];
  }
  for (int b = 0; b < 32; ++b) EXPECT_EQ(rings[b], config.azimuth_steps()) << "ring " << b;
  // The ego's body hides much of the lowest beam's ground, little of the middle ones', as in
  // the real keyframe; upward beams (the top 8 of 32) see nothing here.
  EXPECT_GT(body, 1000);
  EXPECT_LT(ground[0], 0.5 * ground[12]);
  EXPECT_GT(ground[12], 800);
  EXPECT_EQ(ground[31], 0);
}

TEST(LidarSimTest, SensorMovesDuringTheSweep) {
  // The ego drives at 20 m/s, 1 m during the 50 ms sweep. Points are given in the sensor frame
  // at the sweep's end, so the lowest beam's ground ring, a circle about a standing sensor, is
  // measured from origins up to 1 m behind for the early columns.
  World w = EmptyWorld();
  auto ring_range_spread = [&](const LidarSweep& s) {
    double lo = 1e9, hi = -1e9;
    for (size_t i = 0; i + 4 < s.points.size(); i += 5) {
      if (s.points[i + 4] != 0) continue;
      const double r = std::hypot(s.points[i], s.points[i + 1]);
      lo = std::min(lo, r);
      hi = std::max(hi, r);
    }
    return hi - lo;
  };
  Raycaster caster(w);
  Rng rng(1);
  const LidarSweep standing = SimulateSweep(w, ExactLidar(), Lidar(), 0.5, &caster, &rng);
  w.ego.motion = Motion(20, {}, 1, 1, 2);
  const LidarSweep moving = SimulateSweep(w, ExactLidar(), Lidar(), 0.5, &caster, &rng);
  EXPECT_LT(ring_range_spread(standing), 1e-3);
  EXPECT_GT(ring_range_spread(moving), 0.8);
  EXPECT_LT(ring_range_spread(moving), 2.1);
}

}  // namespace
}  // namespace bevel::synthetic
