#include "datasets/synthetic/synthetic_detector.h"

#include <cmath>
#include <map>
#include <random>

#include "datasets/nuscenes/labels.h"
#include "perception/geometry/rigid_transform.h"

namespace bevel::synthetic {
namespace {

// Portable normal and uniform draws (the standard's distributions differ across libraries).
class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}
  double Uniform() { return (engine_() >> 11) * 0x1.0p-53; }
  double Normal() {
    const double u1 = std::max(Uniform(), 1e-300), u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
  }

 private:
  std::mt19937_64 engine_;
};

struct TrackState {
  double ox = 0, oy = 0;  // persistent centre offset
  double size_factor = 1, vx_bias = 0, vy_bias = 0;
  bool started = false;
};

}  // namespace

nuscenes::Results SyntheticDetections(const nuscenes::NuScenes& nusc,
                                      const SyntheticDetectorConfig& config) {
  nuscenes::Results out;
  out.meta_json =
      "{\"use_camera\":true,\"use_lidar\":false,\"use_radar\":false,\"use_map\":false,"
      "\"use_external\":false}";
  Rng rng(config.seed());
  std::map<int32_t, TrackState> tracks;
  // Scenes in order, samples in time order: the AR(1) offsets follow each track in time.
  for (int32_t scene = 0; scene < static_cast<int32_t>(nusc.scenes().size()); ++scene) {
    for (int32_t sample : nusc.SceneSamples(scene)) {
      const std::string token = nusc.samples()[sample].token.ToString();
      out.samples.push_back(token);
      std::vector<nuscenes::ResultBox>& boxes = out.boxes[token];
      const int32_t sd = nusc.SampleDataOf(sample, "LIDAR_TOP");
      const auto& ego = nusc.ego_poses()[nusc.sample_data()[sd].ego_pose];
      for (int32_t a : nusc.SampleAnnotations(sample)) {
        const auto& ann = nusc.sample_annotations()[a];
        if (nusc.CategoryNameOf(ann) != "vehicle.car") continue;
        TrackState& t = tracks[ann.instance];
        const double range = std::hypot(ann.translation[0] - ego.translation[0],
                                        ann.translation[1] - ego.translation[1]);
        const double std = config.position_std_m() + config.position_std_per_m() * range;
        const double rho = t.started ? config.correlation() : 0.0;
        const double fresh = std::sqrt(1 - rho * rho);
        t.ox = rho * t.ox + fresh * std * rng.Normal();
        t.oy = rho * t.oy + fresh * std * rng.Normal();
        if (!t.started) {
          t.size_factor = std::exp(config.size_std() * rng.Normal());
          t.vx_bias = config.velocity_bias_std_mps() * rng.Normal();
          t.vy_bias = config.velocity_bias_std_mps() * rng.Normal();
          t.started = true;
        }
        const double yaw_noise = config.yaw_std_rad() * rng.Normal();
        const double vel_std =
            config.velocity_noise_std_mps() + config.velocity_noise_per_m() * range;
        const double nvx = vel_std * rng.Normal(), nvy = vel_std * rng.Normal();
        const double score = 0.45 + 0.5 * rng.Uniform();
        if (rng.Uniform() < config.miss_probability()) continue;  // draws above stay in step
        nuscenes::ResultBox b;
        b.sample_token = token;
        b.translation = {ann.translation[0] + t.ox, ann.translation[1] + t.oy, ann.translation[2]};
        b.size_wlh = {ann.size_wlh[0] * t.size_factor, ann.size_wlh[1] * t.size_factor,
                      ann.size_wlh[2] * t.size_factor};
        const double yaw = geometry::YawOf(ann.rotation) + yaw_noise;
        b.rotation = geometry::QuaternionFromYaw(geometry::WrapToPi(yaw));
        Eigen::Vector3d v = nuscenes::BoxVelocity(nusc, a);
        if (!v.allFinite()) v.setZero();  // the format needs numbers; a lone box is "static"
        b.velocity = {v.x() + t.vx_bias + nvx, v.y() + t.vy_bias + nvy};
        b.name = "car";
        b.score = score;
        b.attribute_name = v.head<2>().norm() > 0.5 ? "vehicle.moving" : "vehicle.parked";
        boxes.push_back(b);
      }
      // False positives: Poisson count, uniform within 50 m of the ego, mostly low scores.
      const double lambda = config.false_positives_per_sample();
      int count = 0;
      for (double p = std::exp(-lambda), cdf = p, u = rng.Uniform(); u > cdf && count < 50;) {
        ++count;
        p *= lambda / count;
        cdf += p;
      }
      for (int i = 0; i < count; ++i) {
        nuscenes::ResultBox b;
        b.sample_token = token;
        const double r = 50 * std::sqrt(rng.Uniform()), phi = 2 * M_PI * rng.Uniform();
        b.translation = {ego.translation[0] + r * std::cos(phi),
                         ego.translation[1] + r * std::sin(phi), ego.translation[2] + 0.9};
        b.size_wlh = {1.9, 4.5, 1.7};
        b.rotation = geometry::QuaternionFromYaw(geometry::WrapToPi(2 * M_PI * rng.Uniform()));
        b.velocity = {2 * rng.Normal(), 2 * rng.Normal()};
        b.name = "car";
        b.score = 0.4 * std::pow(rng.Uniform(), 2.0);
        b.attribute_name = "vehicle.parked";
        boxes.push_back(b);
      }
    }
  }
  return out;
}

}  // namespace bevel::synthetic
