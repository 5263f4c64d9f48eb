#include "datasets/synthetic/synthetic_detector.h"

#include <cmath>
#include <map>
#include <random>

#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/point_cloud.h"
#include "perception/geometry/rigid_transform.h"
#include "tools/base/json.h"
#include "tools/base/status_macros.h"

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
  int Poisson(double lambda) {
    int count = 0;
    for (double p = std::exp(-lambda), cdf = p, u = Uniform(); u > cdf && count < 50;) {
      ++count;
      p *= lambda / count;
      cdf += p;
    }
    return count;
  }

 private:
  std::mt19937_64 engine_;
};

// A track's centre offset: an Ornstein-Uhlenbeck process in time of unit spread (scaled by each
// frame's std), so that offsets `dt` apart have correlation correlation^(dt / 0.5 s).
struct TrackState {
  double ox = 0, oy = 0;
  double t_s = 0;
  double size_factor = 1;
  bool started = false;
  void Advance(double t, double correlation, Rng& rng) {
    if (!started) {
      ox = rng.Normal();
      oy = rng.Normal();
      started = true;
    } else {
      const double rho = std::pow(correlation, std::max(0.0, t - t_s) / 0.5);
      const double fresh = std::sqrt(std::max(0.0, 1 - rho * rho));
      ox = rho * ox + fresh * rng.Normal();
      oy = rho * oy + fresh * rng.Normal();
    }
    t_s = t;
  }
};

double SecondsOf(const nuscenes::NuScenes& nusc, int32_t annotation) {
  return 1e-6 * static_cast<double>(
                    nusc.samples()[nusc.sample_annotations()[annotation].sample].timestamp_us);
}

Eigen::Vector2d CentreOf(const nuscenes::SampleAnnotation& a) {
  return {a.translation[0], a.translation[1]};
}

// Where the annotated target was at `t` (s): linear between its neighbouring annotations,
// extrapolated from the nearest pair at the ends; a lone annotation stands still.
Eigen::Vector2d CentreAt(const nuscenes::NuScenes& nusc, int32_t a, double t) {
  const auto& ann = nusc.sample_annotations()[a];
  const int32_t other = ann.prev != nuscenes::kNone ? ann.prev : ann.next;
  if (other == nuscenes::kNone) return CentreOf(ann);
  const double ta = SecondsOf(nusc, a), tb = SecondsOf(nusc, other);
  const Eigen::Vector2d pa = CentreOf(ann), pb = CentreOf(nusc.sample_annotations()[other]);
  return pa + (t - ta) / (tb - ta) * (pb - pa);
}

}  // namespace

absl::StatusOr<nuscenes::Results> SyntheticDetections(const nuscenes::NuScenes& nusc,
                                                      const SyntheticDetectorConfig& config) {
  nuscenes::Results out;
  const Json meta = {{"use_camera", false},
                     {"use_lidar", true},
                     {"use_radar", false},
                     {"use_map", false},
                     {"use_external", false}};
  BEVEL_ASSIGN_OR_RETURN(out.meta_json, DumpJson(meta, -1));
  Rng rng(config.seed());
  std::map<int32_t, TrackState> tracks;
  const double span = config.velocity_span_s();
  // Scenes in order, samples in time order: the offsets follow each track in time.
  for (int32_t scene = 0; scene < static_cast<int32_t>(nusc.scenes().size()); ++scene) {
    for (int32_t sample : nusc.SceneSamples(scene)) {
      const std::string token = nusc.samples()[sample].token.ToString();
      out.samples.push_back(token);
      std::vector<nuscenes::ResultBox>& boxes = out.boxes[token];
      const int32_t sd = nusc.SampleDataOf(sample, "LIDAR_TOP");
      const nuscenes::SampleData& lidar = nusc.sample_data()[sd];
      const auto& ego = nusc.ego_poses()[lidar.ego_pose];
      const double t_now = 1e-6 * static_cast<double>(nusc.samples()[sample].timestamp_us);
      std::vector<geometry::Box3d> annotated;
      for (int32_t a : nusc.SampleAnnotations(sample)) {
        const auto& ann = nusc.sample_annotations()[a];
        const std::string category = nusc.CategoryNameOf(ann);
        annotated.push_back(nuscenes::GlobalBox(ann));
        if (category != "vehicle.car" && category != "vehicle.truck") continue;
        TrackState& track = tracks[ann.instance];
        if (!track.started) track.size_factor = std::exp(config.size_std() * rng.Normal());
        const double range = std::hypot(ann.translation[0] - ego.translation[0],
                                        ann.translation[1] - ego.translation[1]);
        // Fewer points, larger errors.
        const double occlusion =
            1.0 - std::min(1.0, ann.num_lidar_pts / std::max(1.0, config.occlusion_points()));
        const double std = (config.position_std_m() + config.position_std_per_m() * range) *
                           (1.0 + config.occlusion_gain() * occlusion);
        // Its box `span` ago (from the sweeps it stacks), then its box now.
        track.Advance(t_now - span, config.correlation(), rng);
        const Eigen::Vector2d before =
            CentreAt(nusc, a, t_now - span) + std * Eigen::Vector2d(track.ox, track.oy);
        track.Advance(t_now, config.correlation(), rng);
        const Eigen::Vector2d offset = std * Eigen::Vector2d(track.ox, track.oy);
        const Eigen::Vector2d now = CentreOf(ann) + offset;
        const double yaw_noise = config.yaw_std_rad() * (1.0 + occlusion) * rng.Normal();
        const double u_miss = rng.Uniform(), u_class = rng.Uniform(), score_noise = rng.Normal();
        if (u_miss < config.miss_probability() * (1.0 + 2.0 * occlusion)) continue;
        nuscenes::ResultBox b;
        b.sample_token = token;
        b.translation = {now.x(), now.y(), ann.translation[2]};
        b.size_wlh = {ann.size_wlh[0] * track.size_factor, ann.size_wlh[1] * track.size_factor,
                      ann.size_wlh[2] * track.size_factor};
        b.rotation = geometry::QuaternionFromYaw(
            geometry::WrapToPi(geometry::YawOf(ann.rotation) + yaw_noise));
        const Eigen::Vector2d v = (now - before) / span;
        b.velocity = {v.x(), v.y()};
        const bool truck = category == "vehicle.truck";
        b.name = (u_class < config.class_confusion_probability()) != truck ? "truck" : "car";
        // The score follows the box's quality: its offset against the car's size, and the points.
        const double quality = std::exp(-0.5 * offset.squaredNorm() / (0.6 * 0.6));
        b.score = std::clamp(0.15 + 0.7 * quality * (1.0 - 0.5 * occlusion) + 0.06 * score_noise,
                             0.01, 0.99);
        b.attribute_name = v.norm() > 0.5 ? "vehicle.moving" : "vehicle.parked";
        boxes.push_back(b);
      }
      auto false_positive = [&](const Eigen::Vector3d& centre, double score) {
        nuscenes::ResultBox b;
        b.sample_token = token;
        b.translation = {centre.x(), centre.y(), centre.z()};
        b.size_wlh = {1.9 * std::exp(0.1 * rng.Normal()), 4.5 * std::exp(0.1 * rng.Normal()), 1.7};
        b.rotation = geometry::QuaternionFromYaw(geometry::WrapToPi(2 * M_PI * rng.Uniform()));
        b.velocity = {0.5 * rng.Normal(), 0.5 * rng.Normal()};  // what its jittering boxes give
        b.name = rng.Uniform() < 0.8 ? "car" : "truck";
        b.score = score;
        b.attribute_name = "vehicle.parked";
        boxes.push_back(b);
      };
      // False positives on clutter: returns off the ground that no annotation explains.
      const int on_clutter = rng.Poisson(config.clutter_false_positives_per_sample());
      if (on_clutter > 0) {
        BEVEL_ASSIGN_OR_RETURN(nuscenes::PointCloud cloud,
                               nuscenes::ReadPcdBin(nusc.PathOf(lidar)));
        const geometry::RigidTransform T_global_from_lidar =
            geometry::RigidTransform::FromNuScenes(ego.translation, ego.rotation) *
            geometry::RigidTransform::FromNuScenes(
                nusc.calibrated_sensors()[lidar.calibrated_sensor].translation,
                nusc.calibrated_sensors()[lidar.calibrated_sensor].rotation);
        std::vector<Eigen::Vector3d> clutter;
        for (size_t i = 0; i < cloud.size(); ++i) {
          const Eigen::Vector3d p(cloud.x(i), cloud.y(i), cloud.z(i));
          const double r = p.head<2>().norm();
          if (r < 3 || r > 50 || p.z() < -1.2 || p.z() > 0.5) continue;  // 0.6-2.3 m up
          const Eigen::Vector3d g = T_global_from_lidar * p;
          bool explained = false;
          for (const geometry::Box3d& box : annotated) {
            if ((box.center_m - g).head<2>().norm() < 0.5 * box.size_wlh_m[1] + 1.0) {
              explained = true;
              break;
            }
          }
          if (!explained) clutter.push_back(g);
        }
        for (int i = 0; i < on_clutter && !clutter.empty(); ++i) {
          const Eigen::Vector3d& p = clutter[static_cast<size_t>(rng.Uniform() * clutter.size())];
          false_positive(p, 0.05 + 0.45 * std::pow(rng.Uniform(), 1.5));
        }
      }
      // And a few anywhere near the ego, mostly with low scores.
      for (int i = rng.Poisson(config.false_positives_per_sample()); i > 0; --i) {
        const double r = 50 * std::sqrt(rng.Uniform()), phi = 2 * M_PI * rng.Uniform();
        false_positive({ego.translation[0] + r * std::cos(phi),
                        ego.translation[1] + r * std::sin(phi), ego.translation[2] + 0.9},
                       0.4 * std::pow(rng.Uniform(), 2.0));
      }
    }
  }
  return out;
}

}  // namespace bevel::synthetic
