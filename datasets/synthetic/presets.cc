#include "datasets/synthetic/presets.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "base/textproto.h"

namespace bevel::synthetic {

absl::StatusOr<SyntheticConfig> PresetConfig(absl::string_view preset, uint64_t seed) {
  SyntheticConfig c;
  if (preset == "tiny") {
    c.set_num_scenes(2);
    c.set_num_val_scenes(1);
    c.set_keyframes_per_scene(8);
    c.set_min_cars(10);
    c.set_max_cars(16);
    // The unit tests' world keeps the classes it had before trailers, construction vehicles,
    // road works and seated pedestrians (their own tests make worlds with them).
    ClassMixConfig& mix = *c.mutable_classes();
    mix.set_construction_fraction(0);
    mix.set_trailer_fraction(0);
    mix.set_parked_trailer_fraction(0);
    mix.set_work_zone_fraction(0);
    mix.set_sitting_fraction(0);
    mix.set_bendy_bus_fraction(0);
  } else if (preset == "mini") {
    // Like v1.0-mini: 10 scenes of 20 s, 8 for training and 2 for validation; bicycles at
    // twelve times nuScenes' share, so that the demo has some to train a model on and to score.
    c.set_num_scenes(10);
    c.mutable_classes()->set_bicycle_fraction(0.3);
    c.set_num_val_scenes(2);
    c.set_keyframes_per_scene(40);
  } else if (preset == "bench") {
    // The benchmark (docs/benchmark.md): scenes of 20 s like mini's, split by scene into 60
    // train, 10 val and 30 test, so that the test split holds about 2,000 windows of about
    // 180 instances.
    c.set_num_scenes(100);
    c.set_num_val_scenes(10);
    c.set_num_test_scenes(30);
    c.set_keyframes_per_scene(40);
    // Buses and cycles at four to six times nuScenes' shares of the vehicles, and 14-48
    // vehicles a scene, so that the test split's windows hold at least 20 instances of each
    // class and 150 cars (issue 30); docs/benchmark.md says so.
    c.set_min_cars(14);
    c.set_max_cars(48);
    c.mutable_classes()->set_bus_fraction(0.12);
    c.mutable_classes()->set_motorcycle_fraction(0.13);
    c.mutable_classes()->set_bicycle_fraction(0.15);
    c.mutable_classes()->set_parked_two_wheeler_fraction(0.1);
    // Trailers, construction vehicles and road works at about twice nuScenes' shares; their
    // velocities count in mAVE, but no issue asks them for 20 test instances.
    c.mutable_classes()->set_construction_fraction(0.05);
    c.mutable_classes()->set_trailer_fraction(0.4);
    c.mutable_classes()->set_parked_trailer_fraction(0.04);
    c.mutable_classes()->set_work_zone_fraction(0.25);
    // No bendy buses yet: the bench regenerated at 9c78955 (docs/benchmark.md) predates them.
    c.mutable_classes()->set_bendy_bus_fraction(0);
  } else if (preset == "trainval-tables") {
    // Real v1.0-trainval: 850 scenes, 34,149 samples, 2.63 M sample_data, 1.17 M annotations.
    c.set_num_scenes(850);
    c.set_num_val_scenes(150);
    c.set_keyframes_per_scene(40);
    c.set_min_cars(60);
    c.set_max_cars(100);
    c.set_write_points(false);
    c.set_camera_sweeps(true);
    c.set_radars(true);
  } else {
    return absl::InvalidArgumentError(
        absl::StrCat("unknown preset '", preset, "' (tiny, mini, bench, trainval-tables)"));
  }
  c.set_preset(std::string(preset));
  c.set_seed(seed);
  // Make the remaining defaults explicit, so that the config written beside the data says all.
  FillScalarDefaults(&c);
  FillScalarDefaults(c.mutable_lidar());
  FillScalarDefaults(c.mutable_traffic());
  FillScalarDefaults(c.mutable_surroundings());
  FillScalarDefaults(c.mutable_timing());
  FillScalarDefaults(c.mutable_labels());
  FillScalarDefaults(c.mutable_classes());
  return c;
}

absl::Status ValidateConfig(const SyntheticConfig& c) {
  auto bad = [](const char* field, const std::string& why) {
    return absl::InvalidArgumentError(absl::StrCat("SyntheticConfig.", field, ": ", why));
  };
  if (c.num_scenes() < 1) return bad("num_scenes", "must be at least 1");
  if (c.num_val_scenes() < 0 || c.num_val_scenes() >= c.num_scenes() + (c.num_scenes() == 1)) {
    return bad("num_val_scenes", absl::StrCat(c.num_val_scenes(), " is outside 0..num_scenes-1"));
  }
  if (c.num_test_scenes() < 0 ||
      (c.num_test_scenes() > 0 && c.num_val_scenes() + c.num_test_scenes() >= c.num_scenes())) {
    return bad("num_test_scenes",
               absl::StrCat(c.num_test_scenes(), " leaves no training scene (num_scenes ",
                            c.num_scenes(), ", num_val_scenes ", c.num_val_scenes(), ")"));
  }
  if (c.keyframes_per_scene() < 2) return bad("keyframes_per_scene", "must be at least 2");
  if (c.sweeps_per_keyframe() < 1) return bad("sweeps_per_keyframe", "must be at least 1");
  if (c.min_cars() < 0 || c.max_cars() < c.min_cars()) {
    return bad("min_cars", "need 0 <= min_cars <= max_cars");
  }
  if (!(c.parked_fraction() >= 0 && c.parked_fraction() <= 1)) {
    return bad("parked_fraction", "must be in [0, 1]");
  }
  if (!(c.min_ego_speed_mps() >= 0 && c.max_ego_speed_mps() >= c.min_ego_speed_mps())) {
    return bad("min_ego_speed_mps", "need 0 <= min_ego_speed_mps <= max_ego_speed_mps");
  }
  // Each thread simulates a scene ahead of the writer and holds its sweeps.
  if (c.num_threads() < 1 || c.num_threads() > 256) return bad("num_threads", "must be in 1..256");
  const LidarConfig& l = c.lidar();
  if (l.beams() < 1 || l.azimuth_steps() < 1) return bad("lidar", "beams and azimuth_steps >= 1");
  if (!(l.max_range_m() > 0 && std::isfinite(l.max_range_m()))) {
    return bad("lidar.max_range_m", "must be positive and finite");
  }
  // Every other number of the world's sub-configs: finite, and in its domain.
  auto in = [&](const char* field, double v, double lo, double hi) -> absl::Status {
    if (std::isfinite(v) && v >= lo && v <= hi) return absl::OkStatus();
    return bad(field, absl::StrCat(v, " is outside [", lo, ", ", hi, "]"));
  };
  const TrafficConfig& t = c.traffic();
  const SurroundingsConfig& s = c.surroundings();
  const TimingConfig& m = c.timing();
  const LabelConfig& b = c.labels();
  const ClassMixConfig& k = c.classes();
  for (const absl::Status& st : {
           in("lidar.range_noise_std_m", l.range_noise_std_m(), 0, 1),
           in("lidar.dropout_near", l.dropout_near(), 0, 1),
           in("lidar.dropout_far", l.dropout_far(), 0, 1),
           in("lidar.dropout_dark", l.dropout_dark(), 0, 1),
           in("lidar.mixed_return_probability", l.mixed_return_probability(), 0, 1),
           in("traffic.min_time_headway_s", t.min_time_headway_s(), 0.1, 10),
           in("traffic.max_time_headway_s", t.max_time_headway_s(), t.min_time_headway_s(), 10),
           in("traffic.standstill_gap_m", t.standstill_gap_m(), 0, 20),
           in("traffic.comfort_decel_mps2", t.comfort_decel_mps2(), 0.1, 10),
           in("traffic.max_decel_mps2", t.max_decel_mps2(), t.comfort_decel_mps2(), 15),
           in("traffic.max_jerk_mps3", t.max_jerk_mps3(), 0.1, 100),
           in("traffic.max_brake_jerk_mps3", t.max_brake_jerk_mps3(), 0.1, 100),
           in("traffic.max_lateral_accel_mps2", t.max_lateral_accel_mps2(), 0.1, 10),
           in("traffic.desired_speed_wander", t.desired_speed_wander(), 0, 0.5),
           in("traffic.pedestrians_per_100m", t.pedestrians_per_100m(), 0, 50),
           in("surroundings.vegetation_per_100m", s.vegetation_per_100m(), 0, 50),
           in("surroundings.fence_probability", s.fence_probability(), 0, 1),
           in("surroundings.parked_gap_min_m", s.parked_gap_min_m(), 0.1, 10),
           in("surroundings.parked_gap_max_m", s.parked_gap_max_m(), s.parked_gap_min_m(), 10),
           in("surroundings.max_slope", s.max_slope(), 0, 0.1),
           in("surroundings.kerb_height_m", s.kerb_height_m(), 0, 0.3),
           in("timing.sweep_period_jitter_us", m.sweep_period_jitter_us(), 0, 5000),
           in("timing.sweep_drop_probability", m.sweep_drop_probability(), 0, 0.2),
           in("timing.keyframe_jitter_s", m.keyframe_jitter_s(), 0, 0.1),
           in("labels.center_jitter_m", b.center_jitter_m(), 0, 1),
           in("labels.height_jitter_m", b.height_jitter_m(), 0, 1),
           in("labels.yaw_jitter_deg", b.yaw_jitter_deg(), 0, 30),
           in("labels.size_jitter", b.size_jitter(), 0, 0.3),
           in("classes.bus_fraction", k.bus_fraction(), 0, 1),
           in("classes.motorcycle_fraction", k.motorcycle_fraction(), 0, 1),
           in("classes.bicycle_fraction", k.bicycle_fraction(), 0,
              1 - k.bus_fraction() - k.motorcycle_fraction()),
           in("classes.parked_two_wheeler_fraction", k.parked_two_wheeler_fraction(), 0, 1),
           in("classes.construction_fraction", k.construction_fraction(), 0,
              1 - k.bus_fraction() - k.motorcycle_fraction() - k.bicycle_fraction()),
           in("classes.trailer_fraction", k.trailer_fraction(), 0, 1),
           in("classes.parked_trailer_fraction", k.parked_trailer_fraction(), 0,
              1 - k.parked_two_wheeler_fraction()),
           in("classes.work_zone_fraction", k.work_zone_fraction(), 0, 1),
           in("classes.sitting_fraction", k.sitting_fraction(), 0, 1),
           in("classes.bendy_bus_fraction", k.bendy_bus_fraction(), 0, 1),
       }) {
    if (!st.ok()) return st;
  }
  return absl::OkStatus();
}

std::string VersionName(const SyntheticConfig& config) {
  return absl::StrCat("v1.0-synthetic-", config.preset());
}

}  // namespace bevel::synthetic
