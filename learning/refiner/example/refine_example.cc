// How another team uses bevel's refiner: this file includes only <bevel/refiner.h> and links
// only libbevel_refiner.so (and Abseil). It plays a made-up LiDAR stream, 20 sweeps a second,
// in which one car drives at 5 m/s past a parked ego vehicle, and asks for the car's velocity
// at every tenth sweep (a keyframe), as a tracker would report it.
//
//   refine_example CHECKPOINT
#include <cmath>
#include <cstdio>
#include <vector>

#include "bevel/refiner.h"

namespace {

// The points a spinning LiDAR would see of a 4.5 x 1.9 x 1.6 m car centred at (x, y) in the
// LiDAR frame, plus a ring of ground points: x, y, z, intensity.
std::vector<float> SweepPoints(double car_x, double car_y) {
  std::vector<float> xyzi;
  for (int i = 0; i < 720; ++i) {  // the ground, 15 m around
    const double a = i * 2 * M_PI / 720;
    xyzi.insert(xyzi.end(), {static_cast<float>(15 * std::cos(a)),
                             static_cast<float>(15 * std::sin(a)), -1.8f, 5.0f});
  }
  for (int u = 0; u <= 20; ++u) {  // the car's near side and top
    for (int v = 0; v <= 8; ++v) {
      const double x = car_x - 2.25 + 4.5 * u / 20, z = -1.8 + 1.6 * v / 8;
      xyzi.insert(xyzi.end(), {static_cast<float>(x), static_cast<float>(car_y - 0.95),
                               static_cast<float>(z), 40.0f});
      xyzi.insert(xyzi.end(), {static_cast<float>(x),
                               static_cast<float>(car_y - 0.95 + 1.9 * v / 8), -0.2f, 30.0f});
    }
  }
  return xyzi;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: refine_example CHECKPOINT\n");
    return 2;
  }
  bevel::refiner::Options options;
  options.T_ego_from_lidar.translation_m = {0.9, 0.0, 1.8};  // LiDAR on the roof
  auto refiner = bevel::refiner::Refiner::Create(argv[1], options);
  if (!refiner.ok()) {
    std::fprintf(stderr, "refine_example: %s\n", refiner.status().ToString().c_str());
    return 1;
  }
  bevel::refiner::Pose T_global_from_ego;  // parked at the map origin
  T_global_from_ego.translation_m = {100.0, 200.0, 0.0};
  constexpr double kSpeedMps = 5.0;
  constexpr int64_t kSweepUs = 50000;
  for (int sweep = 0; sweep <= 80; ++sweep) {
    const int64_t timestamp_us = 1'000'000 + sweep * kSweepUs;
    const double t_s = sweep * kSweepUs * 1e-6;
    const double car_x_ego = -10.0 + kSpeedMps * t_s, car_y_ego = 6.0;
    const std::vector<float> points = SweepPoints(car_x_ego - 0.9, car_y_ego);
    absl::Status added =
        (*refiner)->AddSweep(points.data(), points.size() / 4, T_global_from_ego, timestamp_us);
    if (!added.ok()) {
      std::fprintf(stderr, "refine_example: %s\n", added.ToString().c_str());
      return 1;
    }
    if (sweep % 10 != 0) continue;
    bevel::refiner::Track car;
    car.track_id = "car-1";
    car.box.center_m = {100.0 + car_x_ego, 200.0 + car_y_ego, 0.8};
    car.box.size_wlh_m = {1.9, 4.5, 1.6};
    car.score = 0.9;
    auto results = (*refiner)->Refine(timestamp_us, {car});
    if (!results.ok()) {
      std::fprintf(stderr, "refine_example: %s\n", results.status().ToString().c_str());
      return 1;
    }
    for (const bevel::refiner::Result& r : *results) {
      std::printf("t=%.2f s track %s: %s, velocity from %s", t_s, r.track_id.c_str(),
                  bevel::refiner::OutcomeName(r.outcome),
                  bevel::refiner::VelocitySourceName(r.source));
      if (r.has_velocity) std::printf(" (%.3f, %.3f) m/s", r.velocity_mps[0], r.velocity_mps[1]);
      if (r.prior_mps)
        std::printf(", prior (%.3f, %.3f) m/s", (*r.prior_mps)[0], (*r.prior_mps)[1]);
      if (!r.reason.empty()) std::printf(" [%s]", r.reason.c_str());
      std::printf("\n");
    }
  }
  const bevel::refiner::MemoryUse memory = (*refiner)->BytesHeld();
  std::printf("memory held: %zu bytes (sweeps %zu, keyframes %zu, tracks %zu)\n", memory.total(),
              memory.sweep_bytes, memory.keyframe_bytes, memory.track_bytes);
  // Bad input is an error that names it, and leaves the refiner as it was.
  std::vector<float> bad = SweepPoints(0, 6);
  bad[4 * 3 + 2] = NAN;
  const absl::Status refused =
      (*refiner)->AddSweep(bad.data(), bad.size() / 4, T_global_from_ego, 99'000'000);
  std::printf("a NaN point: %s\n", refused.ToString().c_str());
  return refused.ok() ? 1 : 0;
}
