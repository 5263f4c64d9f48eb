#include "datasets/synthetic/synthetic_detector.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "base/geometry/rigid_transform.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/point_cloud.h"
#include "datasets/nuscenes/results.h"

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

// The least-squares slope of points (t, c) (m/s); for two points their difference over time.
Eigen::Vector2d LineSlope(const std::vector<double>& t, const std::vector<Eigen::Vector2d>& c) {
  if (t.size() == 2) return (c[1] - c[0]) / (t[1] - t[0]);
  double t_mean = 0;
  Eigen::Vector2d c_mean = Eigen::Vector2d::Zero();
  for (size_t i = 0; i < t.size(); ++i) {
    t_mean += t[i];
    c_mean += c[i];
  }
  t_mean /= static_cast<double>(t.size());
  c_mean /= static_cast<double>(t.size());
  double stt = 0;
  Eigen::Vector2d stc = Eigen::Vector2d::Zero();
  for (size_t i = 0; i < t.size(); ++i) {
    stt += (t[i] - t_mean) * (t[i] - t_mean);
    stc += (t[i] - t_mean) * (c[i] - c_mean);
  }
  return stc / stt;
}

// One box of the detector, and the annotation it came from (kNone for a false positive).
struct Detection {
  nuscenes::ResultBox box;
  int32_t annotation = nuscenes::kNone;
  bool own_stream = false;  // a class other than car and truck (Streams)
};

// A keyframe's detections, in the order the results file lists them.
struct KeyframeDetections {
  std::string sample_token;
  std::vector<Detection> detections;
};

// What the detector says a box of class `name` moving at `speed_mps` is doing.
std::string AttributeOf(const std::string& name, double speed_mps) {
  const bool moving = speed_mps > 0.5;
  if (name == "pedestrian") return moving ? "pedestrian.moving" : "pedestrian.standing";
  // A cycle that moves has its rider; one that stands is most often parked.
  if (name == "bicycle" || name == "motorcycle") {
    return moving ? "cycle.with_rider" : "cycle.without_rider";
  }
  if (nuscenes::AttributesOfClass(name).empty()) return "";
  return moving ? "vehicle.moving" : "vehicle.parked";
}

// The name the detector gives an annotation of class `cls`: when the class draw `u_class` falls
// under the confusion probability, a car is called a truck and a truck a car, a bicycle a
// motorcycle and a motorcycle a bicycle, and a bus, a trailer or a construction vehicle a truck.
std::string NameOf(const DetectedClass& cls, const SyntheticDetectorConfig& config,
                   double u_class) {
  const std::string& name = cls.detection_name();
  const bool confused = u_class < config.class_confusion_probability();
  if (name == "car" || name == "truck") return confused != (name == "truck") ? "truck" : "car";
  if (!confused) return name;
  if (name == "bicycle") return "motorcycle";
  if (name == "motorcycle") return "bicycle";
  if (name == "bus" || name == "trailer" || name == "construction_vehicle") return "truck";
  return name;
}

// One annotation's detection at keyframe time `t_now` (none when it is missed), of class
// `cls`, its track's offsets advanced to then. Draws from `rng` in a fixed order.
std::optional<Detection> DetectAnnotation(const nuscenes::NuScenes& nusc,
                                          const SyntheticDetectorConfig& config,
                                          const DetectedClass& cls, int32_t a,
                                          const nuscenes::EgoPose& ego, double t_now,
                                          const std::string& token, TrackState& track, Rng& rng) {
  const auto& ann = nusc.sample_annotations()[a];
  if (!track.started) {
    track.size_factor = std::exp(config.size_std() * cls.size_std_scale() * rng.Normal());
  }
  const double range =
      std::hypot(ann.translation[0] - ego.translation[0], ann.translation[1] - ego.translation[1]);
  // Fewer points, larger errors.
  const double occlusion = 1.0 - std::min(1.0, ann.num_lidar_pts * cls.points_scale() /
                                                   std::max(1.0, config.occlusion_points()));
  const double std = (config.position_std_m() + config.position_std_per_m() * range) *
                     cls.position_std_scale() * (1.0 + config.occlusion_gain() * occlusion);
  // Its boxes over the last `span` (from the sweeps it stacks or the frames it keeps), oldest
  // first; the last is its box now.
  const double span = config.velocity_span_s();
  const int k_boxes = config.velocity_boxes();
  std::vector<double> t_box(k_boxes);
  std::vector<Eigen::Vector2d> c_box(k_boxes);
  for (int k = 0; k + 1 < k_boxes; ++k) {
    t_box[k] = t_now - span + span * k / (k_boxes - 1);
    track.Advance(t_box[k], config.correlation(), rng);
    c_box[k] = CentreAt(nusc, a, t_box[k]) + std * Eigen::Vector2d(track.ox, track.oy);
  }
  track.Advance(t_now, config.correlation(), rng);
  const Eigen::Vector2d offset = std * Eigen::Vector2d(track.ox, track.oy);
  const Eigen::Vector2d now = CentreOf(ann) + offset;
  t_box[k_boxes - 1] = t_now;
  c_box[k_boxes - 1] = now;
  const double yaw_noise =
      config.yaw_std_rad() * cls.yaw_std_scale() * (1.0 + occlusion) * rng.Normal();
  const double u_miss = rng.Uniform(), u_class = rng.Uniform(), score_noise = rng.Normal();
  if (u_miss < config.miss_probability() * cls.miss_scale() * (1.0 + 2.0 * occlusion)) {
    return std::nullopt;
  }
  nuscenes::ResultBox b;
  b.sample_token = token;
  b.translation = {now.x(), now.y(), ann.translation[2]};
  b.size_wlh = {ann.size_wlh[0] * track.size_factor, ann.size_wlh[1] * track.size_factor,
                ann.size_wlh[2] * track.size_factor};
  b.rotation =
      geometry::QuaternionFromYaw(geometry::WrapToPi(geometry::YawOf(ann.rotation) + yaw_noise));
  const Eigen::Vector2d v = LineSlope(t_box, c_box);
  b.velocity = {v.x(), v.y()};
  b.name = NameOf(cls, config, u_class);
  // The score follows the box's quality: its offset against its class's scale (0.6 m for a
  // car), and the points.
  const double scale_m = 0.6 * cls.position_std_scale();
  const double quality = std::exp(-0.5 * offset.squaredNorm() / (scale_m * scale_m));
  b.score =
      std::clamp(0.15 + 0.7 * quality * (1.0 - 0.5 * occlusion) + 0.06 * score_noise, 0.01, 0.99);
  b.attribute_name = AttributeOf(b.name, v.norm());
  return Detection{std::move(b), a};
}

// A false positive at `centre` (global) with `score`: a car-sized box, mostly a car.
Detection FalsePositive(const std::string& token, const Eigen::Vector3d& centre, double score,
                        Rng& rng) {
  nuscenes::ResultBox b;
  b.sample_token = token;
  b.translation = {centre.x(), centre.y(), centre.z()};
  b.size_wlh = {1.9 * std::exp(0.1 * rng.Normal()), 4.5 * std::exp(0.1 * rng.Normal()), 1.7};
  b.rotation = geometry::QuaternionFromYaw(geometry::WrapToPi(2 * M_PI * rng.Uniform()));
  b.velocity = {0.5 * rng.Normal(), 0.5 * rng.Normal()};  // what its jittering boxes give
  b.name = rng.Uniform() < 0.8 ? "car" : "truck";
  b.score = score;
  b.attribute_name = "vehicle.parked";
  return {std::move(b), nuscenes::kNone};
}

// Clutter: the keyframe's returns 0.6-2.3 m up within 50 m (global) that no annotated vehicle's
// box explains.
absl::StatusOr<std::vector<Eigen::Vector3d>> ClutterPoints(
    const nuscenes::NuScenes& nusc, const nuscenes::SampleData& lidar, const nuscenes::EgoPose& ego,
    const std::vector<geometry::Box3d>& annotated) {
  BEVEL_ASSIGN_OR_RETURN(nuscenes::PointCloud cloud, nuscenes::ReadPcdBin(nusc.PathOf(lidar)));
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
  return clutter;
}

// The detector's random streams: car and truck (and the false positives) draw from the seed's
// stream, as they did before any other class was detected; every other class from a stream
// of its own, seeded from the seed and its name.
struct Streams {
  explicit Streams(uint64_t seed) : seed(seed), vehicles(seed) {}
  Rng& Of(const std::string& detection_name) {
    if (IsVehicleStream(detection_name)) return vehicles;
    uint64_t h = 0xcbf29ce484222325ULL;  // FNV-1a: the same on every platform
    for (const unsigned char c : detection_name) h = (h ^ c) * 0x100000001b3ULL;
    return others.try_emplace(detection_name, seed ^ h).first->second;
  }
  static bool IsVehicleStream(const std::string& name) { return name == "car" || name == "truck"; }
  uint64_t seed;
  Rng vehicles;
  std::map<std::string, Rng> others;
};

// The detected class of detection name `name` (nullptr when the class is not detected).
const DetectedClass* ClassOf(const SyntheticDetectorConfig& config, const std::string& name) {
  for (const DetectedClass& c : config.classes()) {
    if (c.detection_name() == name) return &c;
  }
  return nullptr;
}

// Whether an annotation of class `name` explains the returns on it: every vehicle does, the
// classes the devkit gives vehicle or cycle attributes.
bool ExplainsClutter(const std::string& name) {
  return name != "pedestrian" && !nuscenes::AttributesOfClass(name).empty();
}

// The false positives of one keyframe, from the vehicles' stream: on clutter (returns off the
// ground that no vehicle in `annotated` explains), and a few anywhere near the ego.
absl::Status FalsePositives(const nuscenes::NuScenes& nusc, const SyntheticDetectorConfig& config,
                            const nuscenes::SampleData& lidar, const nuscenes::EgoPose& ego,
                            const std::vector<geometry::Box3d>& annotated, const std::string& token,
                            Rng& rng, std::vector<Detection>& detections) {
  const int on_clutter = rng.Poisson(config.clutter_false_positives_per_sample());
  if (on_clutter > 0) {
    BEVEL_ASSIGN_OR_RETURN(const std::vector<Eigen::Vector3d> clutter,
                           ClutterPoints(nusc, lidar, ego, annotated));
    for (int i = 0; i < on_clutter && !clutter.empty(); ++i) {
      const Eigen::Vector3d& p = clutter[static_cast<size_t>(rng.Uniform() * clutter.size())];
      const double score = 0.05 + 0.45 * std::pow(rng.Uniform(), 1.5);
      detections.push_back(FalsePositive(token, p, score, rng));
    }
  }
  for (int i = rng.Poisson(config.false_positives_per_sample()); i > 0; --i) {
    const double r = 50 * std::sqrt(rng.Uniform()), phi = 2 * M_PI * rng.Uniform();
    const Eigen::Vector3d centre(ego.translation[0] + r * std::cos(phi),
                                 ego.translation[1] + r * std::sin(phi), ego.translation[2] + 0.9);
    const double score = 0.4 * std::pow(rng.Uniform(), 2.0);
    detections.push_back(FalsePositive(token, centre, score, rng));
  }
  return absl::OkStatus();
}

// One keyframe's detections: its annotated cars and trucks, the false positives, then every
// other detected class (last, so that the earlier boxes keep their places in the file).
absl::Status DetectKeyframe(const nuscenes::NuScenes& nusc, const SyntheticDetectorConfig& config,
                            int32_t sample, std::map<int32_t, TrackState>& tracks, Streams& streams,
                            KeyframeDetections* out) {
  const std::string& token = out->sample_token;
  std::vector<Detection>& detections = out->detections;
  const int32_t sd = nusc.SampleDataOf(sample, "LIDAR_TOP");
  const nuscenes::SampleData& lidar = nusc.sample_data()[sd];
  const auto& ego = nusc.ego_poses()[lidar.ego_pose];
  const double t_now = 1e-6 * static_cast<double>(nusc.samples()[sample].timestamp_us);
  std::vector<geometry::Box3d> annotated;
  std::vector<std::pair<int32_t, const DetectedClass*>> others;
  for (int32_t a : nusc.SampleAnnotations(sample)) {
    const auto& ann = nusc.sample_annotations()[a];
    const std::string name = nuscenes::DetectionNameOf(nusc.CategoryNameOf(ann));
    // Clutter is what no vehicle explains, whichever classes are detected: a pedestrian may
    // draw a false car.
    if (ExplainsClutter(name)) annotated.push_back(nuscenes::GlobalBox(ann));
    const DetectedClass* cls = ClassOf(config, name);
    if (cls == nullptr) continue;
    if (!Streams::IsVehicleStream(cls->detection_name())) {
      others.emplace_back(a, cls);
      continue;
    }
    std::optional<Detection> d = DetectAnnotation(nusc, config, *cls, a, ego, t_now, token,
                                                  tracks[ann.instance], streams.vehicles);
    if (d) detections.push_back(*std::move(d));
  }
  BEVEL_RETURN_IF_ERROR(
      FalsePositives(nusc, config, lidar, ego, annotated, token, streams.vehicles, detections));
  for (const auto& [a, cls] : others) {
    const int32_t instance = nusc.sample_annotations()[a].instance;
    std::optional<Detection> d =
        DetectAnnotation(nusc, config, *cls, a, ego, t_now, token, tracks[instance],
                         streams.Of(cls->detection_name()));
    if (!d) continue;
    d->own_stream = true;
    detections.push_back(*std::move(d));
  }
  return absl::OkStatus();
}

// The detector itself: every keyframe of every scene, scenes in order and each scene's
// keyframes in time order. Both results files are made from its output.
absl::StatusOr<std::vector<KeyframeDetections>> Detect(const nuscenes::NuScenes& nusc,
                                                       const SyntheticDetectorConfig& given) {
  SyntheticDetectorConfig config = given;
  BEVEL_RETURN_IF_ERROR(ResolveDetectorConfig(&config));
  std::vector<KeyframeDetections> out;
  Streams streams(config.seed());
  std::map<int32_t, TrackState> tracks;
  // Scenes in order, samples in time order: the offsets follow each track in time.
  for (int32_t scene = 0; scene < static_cast<int32_t>(nusc.scenes().size()); ++scene) {
    for (int32_t sample : nusc.SceneSamples(scene)) {
      out.push_back({nusc.samples()[sample].token.ToString(), {}});
      BEVEL_RETURN_IF_ERROR(DetectKeyframe(nusc, config, sample, tracks, streams, &out.back()));
    }
  }
  return out;
}

// The meta object of both files: a lidar-only method.
absl::StatusOr<std::string> MetaJson() {
  const Json meta = {{"use_camera", false},
                     {"use_lidar", true},
                     {"use_radar", false},
                     {"use_map", false},
                     {"use_external", false}};
  return DumpJson(meta, -1);
}

// The identity switches' own stream: a seed apart from the detector's, so that the boxes are
// the same whatever id_switch_probability is.
constexpr uint64_t kSwitchStream = 0x5DEECE66D2545F49ULL;
// And the other classes' switches (Streams): apart from the vehicles', so that theirs stay.
constexpr uint64_t kOtherSwitchStream = 0x2545F4914F6CDD1DULL;

// Each detected class once, by a devkit detection name, its scales finite and at most 100.
absl::Status ValidateClasses(const SyntheticDetectorConfig& c) {
  const std::vector<std::string>& known = nuscenes::DetectionClasses();
  std::set<std::string> seen;
  for (int i = 0; i < c.classes_size(); ++i) {
    const DetectedClass& k = c.classes(i);
    const std::string where = absl::StrCat("SyntheticDetectorConfig.classes[", i, "].");
    if (std::find(known.begin(), known.end(), k.detection_name()) == known.end()) {
      return absl::InvalidArgumentError(absl::StrCat(where, "detection_name: '", k.detection_name(),
                                                     "' is not a detection class; they are ",
                                                     absl::StrJoin(known, ", ")));
    }
    if (!seen.insert(k.detection_name()).second) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "detection_name: '", k.detection_name(), "' is listed twice"));
    }
    for (const auto& [field, v] : {std::pair{"position_std_scale", k.position_std_scale()},
                                   {"yaw_std_scale", k.yaw_std_scale()},
                                   {"size_std_scale", k.size_std_scale()},
                                   {"miss_scale", k.miss_scale()},
                                   {"points_scale", k.points_scale()}}) {
      if (!(std::isfinite(v) && v >= 0 && v <= 100)) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, field, ": ", v, " is outside [0, 100]"));
      }
    }
  }
  return absl::OkStatus();
}

// The classes a grade detects when a config lists none: car and truck as the fields say, and
// the pedestrian with a heading hard to see (a person turns on the spot), a less certain size,
// more misses, and a third of a car's points enough to see it as well. Its offset in metres is
// below a car's to a LiDAR detector and above it to a camera one (as real detectors' pedestrian
// ATE stands to their car ATE: datasets/README.md), several times a car's against its size.
std::vector<DetectedClass> DefaultClasses(const std::string& grade) {
  auto make = [](const char* name, double position, double yaw, double size, double miss,
                 double points) {
    DetectedClass c;
    c.set_detection_name(name);
    c.set_position_std_scale(position);
    c.set_yaw_std_scale(yaw);
    c.set_size_std_scale(size);
    c.set_miss_scale(miss);
    c.set_points_scale(points);
    return c;
  };
  const bool camera = grade == "camera";
  // The bus, motorcycle and bicycle, set on val against per-class logs of real detectors
  // (datasets/README.md): a bus is found with fewer of its points; cycles are thin, turn
  // easily and are missed more, a bicycle most; to a LiDAR detector their offsets are larger
  // against a car's than a pedestrian's are. Trailers and construction vehicles are the
  // classes real detectors find worst (AP 0.2-0.6): long, rare and odd in shape; barriers and
  // cones are found well but placed loosely against their size.
  return {make("car", 1, 1, 1, 1, 1),
          make("truck", 1, 1, 1, 1, 1),
          make("pedestrian", camera ? 1.05 : 0.8, camera ? 6 : 10, 2, camera ? 1.0 : 1.5, 3),
          make("bus", camera ? 0.9 : 1.05, 1.2, 1.5, 1.5, 0.3),
          make("motorcycle", camera ? 1.0 : 1.55, 3, 2, camera ? 1.8 : 3.0, 2.5),
          make("bicycle", camera ? 1.0 : 1.25, 4, 2, camera ? 2.0 : 4.0, 3),
          make("trailer", camera ? 1.3 : 1.4, 2, 1.5, camera ? 3.0 : 2.5, 0.3),
          make("construction_vehicle", camera ? 1.3 : 1.4, 3, 1.5, camera ? 3.5 : 3.0, 0.5),
          make("barrier", camera ? 0.9 : 0.7, 2, 1.5, 1.5, 1.5),
          make("traffic_cone", camera ? 0.8 : 0.6, 1, 2, camera ? 2.0 : 1.5, 3)};
}

}  // namespace

absl::Status ValidateDetectorConfig(const SyntheticDetectorConfig& c) {
  auto in = [](const char* field, double v, double lo, double hi) -> absl::Status {
    if (std::isfinite(v) && v >= lo && v <= hi) return absl::OkStatus();
    return absl::InvalidArgumentError(absl::StrCat("SyntheticDetectorConfig.", field, ": ", v,
                                                   " is outside [", lo, ", ", hi, "]"));
  };
  // A Poisson draw stops at 50 false positives a sample; the span divides a displacement.
  for (const absl::Status& st : {
           in("position_std_m", c.position_std_m(), 0, 10),
           in("position_std_per_m", c.position_std_per_m(), 0, 1),
           in("correlation", c.correlation(), 0, 1),
           in("yaw_std_rad", c.yaw_std_rad(), 0, M_PI),
           in("size_std", c.size_std(), 0, 1),
           in("miss_probability", c.miss_probability(), 0, 1),
           in("false_positives_per_sample", c.false_positives_per_sample(), 0, 50),
           in("occlusion_gain", c.occlusion_gain(), 0, 100),
           in("occlusion_points", c.occlusion_points(), 0, 1e6),
           in("velocity_span_s", c.velocity_span_s(), 0.01, 5),
           in("clutter_false_positives_per_sample", c.clutter_false_positives_per_sample(), 0, 50),
           in("class_confusion_probability", c.class_confusion_probability(), 0, 1),
           in("id_switch_probability", c.id_switch_probability(), 0, 1),
           in("velocity_boxes", c.velocity_boxes(), 2, 50),
       }) {
    if (!st.ok()) return st;
  }
  return ValidateClasses(c);
}

absl::StatusOr<SyntheticDetectorConfig> DetectorGradePreset(const std::string& grade) {
  SyntheticDetectorConfig c;
  if (grade == "lidar") {
    // A multi-sweep LiDAR detector: centimetre-level boxes near the ego, few misses, few and
    // low-scored false positives, velocity from a line through its boxes over ten sweeps.
    c.set_position_std_m(0.10);
    c.set_position_std_per_m(0.003);
    c.set_correlation(0.93);
    c.set_yaw_std_rad(0.03);
    c.set_size_std(0.03);
    c.set_miss_probability(0.03);
    c.set_false_positives_per_sample(0.5);
    c.set_occlusion_gain(1.0);
    c.set_velocity_span_s(0.45);
    c.set_velocity_boxes(10);
    c.set_clutter_false_positives_per_sample(0.5);
    c.set_class_confusion_probability(0.01);
    c.set_id_switch_probability(0.01);
  } else if (grade == "camera") {
    // A temporal camera detector: decimetre boxes that worsen with depth, more misses and false
    // positives, velocity from a line through its last three keyframe boxes.
    c.set_position_std_m(0.32);
    c.set_position_std_per_m(0.010);
    c.set_correlation(0.92);
    c.set_yaw_std_rad(0.08);
    c.set_size_std(0.08);
    c.set_miss_probability(0.08);
    c.set_false_positives_per_sample(1.5);
    c.set_occlusion_gain(1.0);
    c.set_velocity_span_s(1.0);
    c.set_velocity_boxes(3);
    c.set_clutter_false_positives_per_sample(2.0);
    c.set_class_confusion_probability(0.05);
    c.set_id_switch_probability(0.03);
  } else {
    return absl::InvalidArgumentError(absl::StrCat("SyntheticDetectorConfig.grade: '", grade,
                                                   "' is not a grade; the grades are \"\", "
                                                   "\"lidar\" and \"camera\""));
  }
  c.set_grade(grade);
  FillScalarDefaults(&c);
  for (DetectedClass& k : DefaultClasses(grade)) *c.add_classes() = std::move(k);
  return c;
}

absl::Status ResolveDetectorConfig(SyntheticDetectorConfig* config) {
  if (!config->grade().empty()) {
    BEVEL_ASSIGN_OR_RETURN(SyntheticDetectorConfig preset, DetectorGradePreset(config->grade()));
    Overlay(*config, &preset);
    *config = preset;
  }
  FillScalarDefaults(config);
  if (config->classes().empty()) {
    for (DetectedClass& c : DefaultClasses(config->grade())) *config->add_classes() = std::move(c);
  }
  for (DetectedClass& c : *config->mutable_classes()) FillScalarDefaults(&c);
  return ValidateDetectorConfig(*config);
}

absl::StatusOr<nuscenes::Results> SyntheticDetections(const nuscenes::NuScenes& nusc,
                                                      const SyntheticDetectorConfig& config) {
  BEVEL_ASSIGN_OR_RETURN(std::vector<KeyframeDetections> keyframes, Detect(nusc, config));
  nuscenes::Results out;
  BEVEL_ASSIGN_OR_RETURN(out.meta_json, MetaJson());
  for (KeyframeDetections& k : keyframes) {
    out.samples.push_back(k.sample_token);
    std::vector<nuscenes::ResultBox>& boxes = out.boxes[k.sample_token];
    for (Detection& d : k.detections) boxes.push_back(std::move(d.box));
  }
  return out;
}

absl::StatusOr<nuscenes::Results> SyntheticTracks(const nuscenes::NuScenes& nusc,
                                                  const SyntheticDetectorConfig& config) {
  BEVEL_ASSIGN_OR_RETURN(std::vector<KeyframeDetections> keyframes, Detect(nusc, config));
  nuscenes::Results out;
  out.tracking = true;
  BEVEL_ASSIGN_OR_RETURN(out.meta_json, MetaJson());
  // Car, truck and false-positive boxes take their ids first, every other class's after them
  // from a switch stream of its own: adding a class leaves the others' ids as they were.
  Rng switches(config.seed() ^ kSwitchStream), other_switches(config.seed() ^ kOtherSwitchStream);
  int64_t next_id = 0;
  auto fresh_id = [&next_id] { return absl::StrCat(next_id++); };
  // Instance -> its current track id.
  std::map<int32_t, std::string> track_of;
  auto assign = [&](const Detection& d, nuscenes::ResultBox& b, Rng& rng) {
    if (d.annotation == nuscenes::kNone) {
      b.tracking_id = fresh_id();
      return;
    }
    const int32_t instance = nusc.sample_annotations()[d.annotation].instance;
    auto [it, first] = track_of.try_emplace(instance);
    // One draw per detection after the first, whatever the probability: a smaller
    // probability switches at a subset of the keyframes a larger one switches at.
    if (first || rng.Uniform() < config.id_switch_probability()) it->second = fresh_id();
    b.tracking_id = it->second;
  };
  for (const bool own_stream : {false, true}) {
    for (KeyframeDetections& k : keyframes) {
      std::vector<nuscenes::ResultBox>& boxes = out.boxes[k.sample_token];
      if (!own_stream) {
        out.samples.push_back(k.sample_token);
        for (Detection& d : k.detections) boxes.push_back(std::move(d.box));
      }
      for (size_t i = 0; i < k.detections.size(); ++i) {
        if (k.detections[i].own_stream != own_stream) continue;
        boxes[i].attribute_name.clear();  // a TrackingBox has no attribute
        assign(k.detections[i], boxes[i], own_stream ? other_switches : switches);
      }
    }
  }
  // The devkit tracks seven classes: construction vehicles, barriers and cones are detected but
  // not tracked (after every id is drawn, so that the tracked classes keep theirs).
  const std::vector<std::string>& tracked = nuscenes::TrackingClasses();
  for (auto& [sample, boxes] : out.boxes) {
    boxes.erase(std::remove_if(boxes.begin(), boxes.end(),
                               [&](const nuscenes::ResultBox& b) {
                                 return std::find(tracked.begin(), tracked.end(), b.name) ==
                                        tracked.end();
                               }),
                boxes.end());
  }
  return out;
}

}  // namespace bevel::synthetic
