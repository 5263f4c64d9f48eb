#include "datasets/synthetic/generator.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/file.h"
#include "base/parallel.h"
#include "base/splitmix.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/dataset_builder.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/point_cloud.h"
#include "datasets/nuscenes/windows.pb.h"
#include "datasets/synthetic/lidar_sim.h"
#include "datasets/synthetic/presets.h"
#include "datasets/synthetic/world.h"

namespace bevel::synthetic {
namespace {

using geometry::RigidTransform;
using nuscenes::DatasetBuilder;

constexpr int64_t kSweepUs = 50'000;  // 20 Hz
constexpr int64_t kFirstTimestampUs = 1'600'000'000'000'000;
constexpr int64_t kSceneSpacingUs = 120'000'000;

constexpr const char* kRadarChannels[5] = {"RADAR_FRONT", "RADAR_FRONT_LEFT", "RADAR_FRONT_RIGHT",
                                           "RADAR_BACK_LEFT", "RADAR_BACK_RIGHT"};

// nuScenes' LIDAR_TOP calibration: 0.94 m ahead of the rear axle, 1.84 m up, turned by -90
// degrees about z (its +x points to the ego's right).
RigidTransform LidarCalibration() {
  return RigidTransform::FromNuScenes({0.943713, 0.0, 1.84023},
                                      geometry::QuaternionFromYaw(-M_PI / 2));
}

// When the sweeps and keyframes of a scene fall, in microseconds from its first sweep: the
// lidar's period jitters and now and then a sweep is lost; keyframes are the sweeps nearest to
// a 2 Hz trigger that jitters itself.
struct Timeline {
  std::vector<int64_t> sweep_us;
  std::vector<int> keyframes;  // indices into sweep_us
};

Timeline MakeTimeline(const SyntheticConfig& config, int scene) {
  Rng rng(SplitMix64(SplitMix64(config.seed() ^ 0x7157ULL) + static_cast<uint64_t>(scene)));
  const TimingConfig& c = config.timing();
  const int S = config.sweeps_per_keyframe();
  Timeline out;
  out.sweep_us.push_back(0);
  out.keyframes.push_back(0);
  for (int k = 1; k < config.keyframes_per_scene(); ++k) {
    const double trigger_us = 1e6 * (k * S * 0.05 + rng.Normal(0, c.keyframe_jitter_s()));
    while (static_cast<double>(out.sweep_us.back()) < trigger_us + kSweepUs) {
      int64_t period = kSweepUs + std::llround(rng.Normal(0, c.sweep_period_jitter_us()));
      if (rng.Bernoulli(c.sweep_drop_probability())) period += kSweepUs;  // a lost sweep
      out.sweep_us.push_back(out.sweep_us.back() + std::max<int64_t>(period, kSweepUs / 2));
    }
    int best = out.keyframes.back() + 1;
    for (int j = best; j < static_cast<int>(out.sweep_us.size()); ++j) {
      if (std::abs(static_cast<double>(out.sweep_us[j]) - trigger_us) <
          std::abs(static_cast<double>(out.sweep_us[best]) - trigger_us)) {
        best = j;
      }
    }
    out.keyframes.push_back(best);
  }
  out.sweep_us.resize(out.keyframes.back() + 1);
  return out;
}

// An annotator's box: the true box with jitter in the centre and yaw, and the instance's size.
geometry::Box3d LabelBox(const geometry::Box3d& truth, const Eigen::Vector3d& size_factor,
                         const LabelConfig& c, Rng& rng) {
  geometry::Box3d box = truth;
  box.center_m.x() += rng.Normal(0, c.center_jitter_m());
  box.center_m.y() += rng.Normal(0, c.center_jitter_m());
  box.center_m.z() += rng.Normal(0, c.height_jitter_m());
  for (int i = 0; i < 3; ++i) box.size_wlh_m[i] *= size_factor[i];
  box.rotation = geometry::QuaternionFromYaw(
      geometry::WrapToPi(truth.yaw_rad() + rng.Normal(0, c.yaw_jitter_deg() * M_PI / 180)));
  return box;
}

// What a worker computes for one scene.
struct SceneSim {
  absl::Status status;
  World world;
  Timeline timeline;
  // [keyframe][agent]: the annotator's box. Agents are the world's vehicles, then its
  // pedestrians (agent V + p is pedestrian p).
  std::vector<std::vector<geometry::Box3d>> labels;
  // [keyframe][agent]: lidar returns at that keyframe's sweep and visibility level.
  std::vector<std::vector<int32_t>> points;
  std::vector<std::vector<int32_t>> visibility;
  int64_t lidar_points = 0;
  int64_t rays = 0;
  double seconds = 0;
};

std::string LidarFile(const World& w, int64_t ts, bool keyframe) {
  return absl::StrCat(keyframe ? "samples" : "sweeps", "/LIDAR_TOP/", w.scene_name, "__LIDAR_TOP__",
                      ts, ".pcd.bin");
}

int64_t SceneStartUs(int scene) { return kFirstTimestampUs + scene * kSceneSpacingUs; }

double PlanarDistance(const geometry::Box3d& box, const RigidTransform& ego) {
  return std::hypot(box.center_m.x() - ego.translation().x(),
                    box.center_m.y() - ego.translation().y());
}

int32_t PointsInBox(const std::vector<float>& points, const geometry::Box3d& box_global,
                    const RigidTransform& T_global_from_lidar) {
  const RigidTransform T_box_from_lidar = box_global.pose().inverse() * T_global_from_lidar;
  const Eigen::Vector3d half(0.5 * box_global.size_wlh_m[1], 0.5 * box_global.size_wlh_m[0],
                             0.5 * box_global.size_wlh_m[2]);
  // Cheap rejection in the sensor frame first: the box's bounding sphere.
  const Eigen::Vector3d centre = T_global_from_lidar.inverse() * box_global.center_m;
  const double r2 = half.squaredNorm();
  int32_t n = 0;
  for (size_t i = 0; i + 4 < points.size(); i += 5) {
    const Eigen::Vector3d p(points[i], points[i + 1], points[i + 2]);
    if ((p - centre).squaredNorm() > r2) continue;
    const Eigen::Vector3d q = T_box_from_lidar * p;
    if (std::abs(q.x()) <= half.x() && std::abs(q.y()) <= half.y() && std::abs(q.z()) <= half.z()) {
      ++n;
    }
  }
  return n;
}

// Every agent's annotation box at every keyframe, from a stream of their own, so that the
// lidar's draws do not move them; the pedestrians' from a second one, so that the vehicles'
// labels are those of the world before pedestrians were annotated.
std::vector<std::vector<geometry::Box3d>> SceneLabels(const SyntheticConfig& config, int scene,
                                                      const World& w, const Timeline& timeline) {
  const size_t V = w.vehicles.size(), P = w.pedestrians.size();
  Rng label_rng(SplitMix64(SplitMix64(config.seed() ^ 0x1abe15ULL) + static_cast<uint64_t>(scene)));
  Rng pedestrian_rng(
      SplitMix64(SplitMix64(config.seed() ^ 0x9ede57ULL) + static_cast<uint64_t>(scene)));
  auto size_factor = [&](Rng& rng) {
    Eigen::Vector3d f;
    for (int i = 0; i < 3; ++i) f[i] = std::exp(rng.Normal(0, config.labels().size_jitter()));
    return f;
  };
  std::vector<Eigen::Vector3d> factor(V + P);
  for (size_t v = 0; v < V; ++v) factor[v] = size_factor(label_rng);
  for (size_t p = 0; p < P; ++p) factor[V + p] = size_factor(pedestrian_rng);
  std::vector<std::vector<geometry::Box3d>> labels(timeline.keyframes.size(),
                                                   std::vector<geometry::Box3d>(V + P));
  for (size_t k = 0; k < labels.size(); ++k) {
    const double t = 1e-6 * static_cast<double>(timeline.sweep_us[timeline.keyframes[k]]);
    for (size_t v = 0; v < V; ++v) {
      labels[k][v] = LabelBox(w.vehicles[v].BoxAt(t), factor[v], config.labels(), label_rng);
    }
    for (size_t p = 0; p < P; ++p) {
      labels[k][V + p] =
          LabelBox(w.pedestrians[p].BoxAt(t), factor[V + p], config.labels(), pedestrian_rng);
    }
  }
  return labels;
}

// One keyframe's visibility level per agent within the annotation range, from the sensor with
// every agent where it truly is (and, for tables-only presets, a plausible point count). The
// vehicles' is measured among the vehicles alone, as before pedestrians were annotated; a
// pedestrian's among the vehicles and the other pedestrians.
void SceneVisibility(const SyntheticConfig& config, const World& w, double t,
                     const RigidTransform& T_ego_from_lidar, Raycaster* caster,
                     std::vector<int32_t>* visibility, std::vector<int32_t>* points) {
  const RigidTransform ego = w.ego.PoseAt(t);
  const size_t V = w.vehicles.size(), A = V + w.pedestrians.size();
  std::vector<OrientedBox> shapes;
  std::vector<geometry::Box3d> boxes(A);
  for (size_t v = 0; v < V; ++v) {
    boxes[v] = w.vehicles[v].BoxAt(t);
    VehicleShape(w.vehicles[v], static_cast<int32_t>(v), boxes[v], &shapes);
  }
  const Eigen::Vector3d viewpoint = (ego * T_ego_from_lidar).translation();
  // Agents [from, to) against the shapes set so far.
  auto measure = [&](size_t from, size_t to) {
    caster->SetDynamic(shapes);
    for (size_t a = from; a < to; ++a) {
      const double d = PlanarDistance(boxes[a], ego);
      if (d > config.annotation_range_m()) continue;
      (*visibility)[a] = VisibilityLevel(*caster, boxes[a], static_cast<int32_t>(a), viewpoint);
      if (!config.write_points()) {
        // Tables only: a plausible count, falling with the square of the range (a
        // pedestrian's also with its side's area against a car's, 4.6 m by 1.73 m).
        const double face =
            a < V ? 1.0 : boxes[a].size_wlh_m[1] * boxes[a].size_wlh_m[2] / (4.6 * 1.73);
        (*points)[a] = static_cast<int32_t>(
            std::lround(6000.0 * face * (*visibility)[a] / 4.0 / std::max(9.0, d * d)));
      }
    }
  };
  measure(0, V);
  for (size_t a = V; a < A; ++a) {
    boxes[a] = w.pedestrians[a - V].BoxAt(t);
    PedestrianShape(w.pedestrians[a - V], t, boxes[a], static_cast<int32_t>(a), &shapes);
  }
  measure(V, A);
}

SceneSim SimulateScene(const SyntheticConfig& config, int scene, const std::string& out_dir) {
  const auto start = std::chrono::steady_clock::now();
  SceneSim sim;
  sim.world = MakeWorld(config, scene);
  const World& w = sim.world;
  const int K = config.keyframes_per_scene();
  const size_t V = w.vehicles.size(), A = V + w.pedestrians.size();
  sim.timeline = MakeTimeline(config, scene);
  sim.points.assign(K, std::vector<int32_t>(A, 0));
  sim.visibility.assign(K, std::vector<int32_t>(A, 0));
  sim.labels = SceneLabels(config, scene, w, sim.timeline);
  Raycaster caster(w);
  Rng rng(SplitMix64(SplitMix64(config.seed() ^ 0x11da5ULL) + static_cast<uint64_t>(scene)));
  const RigidTransform T_ego_from_lidar = LidarCalibration();
  const int64_t t0 = SceneStartUs(scene);
  int k = 0;  // the next keyframe
  for (size_t sweep = 0; sweep < sim.timeline.sweep_us.size(); ++sweep) {
    const bool keyframe = sim.timeline.keyframes[k] == static_cast<int>(sweep);
    const int64_t ts = t0 + sim.timeline.sweep_us[sweep];
    const double t = 1e-6 * static_cast<double>(ts - t0);
    if (config.write_points()) {
      LidarSweep lidar = SimulateSweep(w, config.lidar(), T_ego_from_lidar, t, &caster, &rng);
      sim.lidar_points += static_cast<int64_t>(lidar.points.size() / 5);
      const absl::Status status = nuscenes::WritePcdBin(
          absl::StrCat(out_dir, "/", LidarFile(w, ts, keyframe)), lidar.points);
      if (!status.ok()) {
        sim.status = status;
        return sim;
      }
      if (keyframe) {
        // num_lidar_pts as the devkit counts it: every point inside the annotation box.
        const RigidTransform T_global_from_lidar = w.ego.PoseAt(t) * T_ego_from_lidar;
        for (size_t a = 0; a < A; ++a) {
          sim.points[k][a] = PointsInBox(lidar.points, sim.labels[k][a], T_global_from_lidar);
        }
      }
    }
    if (!keyframe) continue;
    SceneVisibility(config, w, t, T_ego_from_lidar, &caster, &sim.visibility[k], &sim.points[k]);
    ++k;
  }
  sim.rays = caster.rays_cast();
  sim.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return sim;
}

std::string Describe(const World& w) {
  std::map<std::string, int> counts;
  std::map<std::string, int> kinds;
  for (const Vehicle& v : w.vehicles) {
    ++counts[BehaviourName(v.behaviour)];
    if (v.kind != VehicleKind::kCar) ++kinds[CategoryOf(v.kind)];
  }
  std::string out = absl::StrCat("synthetic: ", w.vehicles.size(), " vehicles (");
  bool first = true;
  for (const auto& [name, n] : counts) {
    absl::StrAppend(&out, first ? "" : ", ", n, " ", name);
    first = false;
  }
  absl::StrAppend(&out, ")");
  for (const auto& [category, n] : kinds) absl::StrAppend(&out, ", ", n, " ", category);
  absl::StrAppend(&out, ", ", w.pedestrians.size(), " pedestrians, ", w.structures.size(),
                  " structures, ", w.roads.size() - 1, " crossings");
  return out;
}

}  // namespace

namespace {

// Turns simulated scenes, in scene order, into the tables.
class TableAssembler {
 public:
  TableAssembler(const SyntheticConfig& config, const std::string& out_dir)
      : config_(config), b_(SplitMix64(config.seed())) {
    b_.AddStandardTaxonomy();
    rig_ = b_.AddNuScenesRig();
    if (config.radars()) AddRadars();
    report_.dataroot = out_dir;
    report_.version = VersionName(config);
    for (const char* name : {"train", "val"}) split_file_.add_splits()->set_name(name);
    if (config.num_test_scenes() > 0) split_file_.add_splits()->set_name("test");
  }

  // The split of scene `s`: 0 train, 1 val, 2 test (the last scenes).
  int SplitOf(int s) const {
    const int N = config_.num_scenes(), T = config_.num_test_scenes();
    return s >= N - T ? 2 : s >= N - T - config_.num_val_scenes() ? 1 : 0;
  }

  void AddScene(int s, const SceneSim& sim) {
    const World& w = sim.world;
    split_file_.mutable_splits(SplitOf(s))->add_scenes(w.scene_name);
    const int32_t log = b_.AddLog("synthetic-town", absl::StrCat(w.scene_name, "-log"));
    logs_.push_back(log);
    const int32_t scene = b_.AddScene(w.scene_name, Describe(w), log);
    std::vector<int32_t> instance_of(w.vehicles.size() + w.pedestrians.size(), nuscenes::kNone);
    for (int k = 0; k < config_.keyframes_per_scene(); ++k) {
      AddKeyframe(s, sim, scene, k, &instance_of);
    }
    report_.lidar_points += sim.lidar_points;
    report_.rays += sim.rays;
  }

  absl::StatusOr<GenerationReport> Write() {
    const std::string& out_dir = report_.dataroot;
    const std::string& version = report_.version;
    b_.AddMap("semantic_prior", "maps/synthetic.png", logs_);
    // The tables go into a staging sibling of the version folder, which takes its place only
    // when all of them are written: a version folder, once there, is whole.
    const std::string target = absl::StrCat(out_dir, "/", version);
    BEVEL_ASSIGN_OR_RETURN(const std::string staged, MakeStagingDirectory(target));
    const std::string staged_version = staged.substr(out_dir.size() + 1);
    BEVEL_RETURN_IF_ERROR(b_.Write(out_dir, staged_version));
    BEVEL_RETURN_IF_ERROR(WriteTextProto(absl::StrCat(staged, "/splits.textproto"), split_file_));
    BEVEL_RETURN_IF_ERROR(WriteTextProto(absl::StrCat(staged, "/synthetic.textproto"), config_));
    BEVEL_RETURN_IF_ERROR(ReplaceDirectory(staged, target));
    if (config_.write_points()) BEVEL_RETURN_IF_ERROR(RemoveStalePointFiles(out_dir));
    report_.samples = static_cast<int64_t>(b_.tables().sample.size());
    report_.sample_data = static_cast<int64_t>(b_.tables().sample_data.size());
    report_.annotations = static_cast<int64_t>(b_.tables().sample_annotation.size());
    return report_;
  }

 private:
  void AddRadars() {
    static constexpr double kRadarMount[5][4] = {{3.41, 0.0, 0.5, 0},
                                                 {2.42, 0.8, 0.5, 90},
                                                 {2.42, -0.8, 0.5, -90},
                                                 {-0.56, 0.6, 0.5, 180},
                                                 {-0.56, -0.6, 0.5, 180}};
    for (int r = 0; r < 5; ++r) {
      const int32_t sensor = b_.AddSensor(kRadarChannels[r], "radar");
      radars_.push_back(b_.AddCalibratedSensor(
          sensor, RigidTransform::FromNuScenes(
                      {kRadarMount[r][0], kRadarMount[r][1], kRadarMount[r][2]},
                      geometry::QuaternionFromYaw(kRadarMount[r][3] * M_PI / 180))));
    }
  }

  // One keyframe: its sample, the LIDAR_TOP sweeps since the previous keyframe, the cameras'
  // (and radars') frames, and the annotations of the vehicles the sensor sees within range.
  void AddKeyframe(int s, const SceneSim& sim, int32_t scene, int k,
                   std::vector<int32_t>* instance_of) {
    const World& w = sim.world;
    const Timeline& timeline = sim.timeline;
    const int64_t t0 = SceneStartUs(s);
    auto ego_at = [&](int64_t ts) { return w.ego.PoseAt(1e-6 * static_cast<double>(ts - t0)); };
    const int key_sweep = timeline.keyframes[k];
    const int64_t t_key = t0 + timeline.sweep_us[key_sweep];
    const int32_t sample = b_.AddSample(scene, t_key);
    for (int j = k > 0 ? timeline.keyframes[k - 1] + 1 : key_sweep; j < key_sweep; ++j) {
      const int64_t ts = t0 + timeline.sweep_us[j];
      b_.AddSampleData(sample, rig_.lidar, ts, ego_at(ts), false, LidarFile(w, ts, false));
    }
    b_.AddSampleData(sample, rig_.lidar, t_key, ego_at(t_key), true, LidarFile(w, t_key, true));
    const int64_t t_prev = k > 0 ? t0 + timeline.sweep_us[timeline.keyframes[k - 1]] : -1;
    for (int c = 0; c < 6; ++c) {
      AddFrames(w, ego_at, sample, rig_.cameras[c], nuscenes::kCameraChannels[c], t_prev, t_key,
                true);
    }
    for (size_t r = 0; r < radars_.size(); ++r) {
      AddFrames(w, ego_at, sample, radars_[r], kRadarChannels[r], t_prev, t_key, false);
    }
    const double t = 1e-6 * static_cast<double>(t_key - t0);
    const RigidTransform ego = w.ego.PoseAt(t);
    for (size_t v = 0; v < w.vehicles.size(); ++v) {
      const Vehicle& vehicle = w.vehicles[v];
      AnnotateAgent(sim, k, sample, ego, {s, AgentKind::kVehicle, static_cast<int32_t>(v)},
                    vehicle.BoxAt(t), CategoryOf(vehicle.kind), vehicle.AttributeAt(t),
                    instance_of);
    }
    // The pedestrians after the vehicles, so that the vehicles' records keep their order.
    for (size_t p = 0; p < w.pedestrians.size(); ++p) {
      const Pedestrian& pedestrian = w.pedestrians[p];
      AnnotateAgent(sim, k, sample, ego, {s, AgentKind::kPedestrian, static_cast<int32_t>(p)},
                    pedestrian.BoxAt(t), "human.pedestrian.adult", pedestrian.Attribute(),
                    instance_of);
    }
  }

  // An agent's annotation at keyframe k where it is within the annotation range and (with
  // point files) has a lidar point; its instance is made at its first annotation.
  void AnnotateAgent(const SceneSim& sim, int k, int32_t sample, const RigidTransform& ego,
                     const AgentRef& agent, const geometry::Box3d& truth, const char* category,
                     const char* attribute, std::vector<int32_t>* instance_of) {
    const size_t a = agent.kind == AgentKind::kVehicle
                         ? static_cast<size_t>(agent.index)
                         : sim.world.vehicles.size() + static_cast<size_t>(agent.index);
    if (PlanarDistance(truth, ego) > config_.annotation_range_m()) return;
    const int32_t points = sim.points[k][a];
    if (config_.write_points() && points == 0) return;
    if ((*instance_of)[a] == nuscenes::kNone) {
      (*instance_of)[a] = b_.AddInstance(category);
      report_.instance_agent.push_back(agent);
      ++report_.instances_per_category[category][SplitOf(agent.scene)];
    }
    // A barrier or a cone has no attribute ("").
    std::vector<std::string> attributes;
    if (*attribute != '\0') attributes.push_back(attribute);
    b_.AddAnnotation((*instance_of)[a], sample, sim.labels[k][a], std::max(1, sim.visibility[k][a]),
                     attributes, points);
  }

  // Regeneration (another seed, other sweep times) writes other point files than the dataroot's
  // earlier generation of this preset did: the point files named after this preset's scenes
  // ("synthetic-<preset>-") that the new tables do not name are removed, once the new tables are
  // in place (killed before, the old dataset stays whole; killed after, only unnamed files are
  // left, which the next generation removes). Other presets' files and any other file stay.
  absl::Status RemoveStalePointFiles(const std::string& out_dir) {
    absl::flat_hash_set<std::string> named;
    for (const nuscenes::SampleData& sd : b_.tables().sample_data) {
      named.insert(std::string(sd.filename));
    }
    const std::string prefix = absl::StrCat("synthetic-", config_.preset(), "-");
    for (const char* folder : {"samples/LIDAR_TOP", "sweeps/LIDAR_TOP"}) {
      std::error_code error;
      for (const auto& entry :
           std::filesystem::directory_iterator(absl::StrCat(out_dir, "/", folder), error)) {
        const std::string name = entry.path().filename().string();
        if (!entry.is_regular_file() || !absl::StartsWith(name, prefix) ||
            !absl::EndsWith(name, ".pcd.bin") || named.contains(absl::StrCat(folder, "/", name))) {
          continue;
        }
        if (!std::filesystem::remove(entry.path(), error) && error) {
          return absl::InternalError(absl::StrCat(entry.path().string(),
                                                  ": cannot remove a point file of an earlier "
                                                  "generation: ",
                                                  error.message()));
        }
        ++report_.removed_point_files;
      }
      if (error) {
        return absl::InternalError(
            absl::StrCat(out_dir, "/", folder, ": cannot list: ", error.message()));
      }
    }
    return absl::OkStatus();
  }

  // A camera's or radar's keyframe record, and the frames between keyframes when asked for
  // (about 12 Hz).
  template <typename EgoAt>
  void AddFrames(const World& w, const EgoAt& ego_at, int32_t sample, int32_t calibrated,
                 const std::string& channel, int64_t t_prev, int64_t t_key, bool image) {
    const char* ext = image ? ".jpg" : ".pcd";
    const int32_t width = image ? rig_.image_width : 0, height = image ? rig_.image_height : 0;
    if (config_.camera_sweeps() && t_prev >= 0) {
      for (int j = 1; j < 6; ++j) {
        const int64_t ts = t_prev + j * (t_key - t_prev) / 6;
        b_.AddSampleData(
            sample, calibrated, ts, ego_at(ts), false,
            absl::StrCat("sweeps/", channel, "/", w.scene_name, "__", channel, "__", ts, ext),
            width, height);
      }
    }
    b_.AddSampleData(
        sample, calibrated, t_key, ego_at(t_key), true,
        absl::StrCat("samples/", channel, "/", w.scene_name, "__", channel, "__", t_key, ext),
        width, height);
  }

  const SyntheticConfig& config_;
  DatasetBuilder b_;
  DatasetBuilder::Rig rig_;
  std::vector<int32_t> radars_;
  std::vector<int32_t> logs_;
  nuscenes::SceneSplit split_file_;
  GenerationReport report_;
};

}  // namespace

namespace {

absl::StatusOr<GenerationReport> GenerateInto(const SyntheticConfig& config,
                                              const std::string& out_dir,
                                              const ProgressFn& progress) {
  BEVEL_RETURN_IF_ERROR(MakeDirectories(out_dir));
  // What a killed generation left: its staging folder and torn temporaries. The point files it
  // finished are whole and are written again with the same bytes.
  for (const char* dir : {"", "/samples/LIDAR_TOP", "/sweeps/LIDAR_TOP", "/maps"}) {
    const std::string path =
        *dir == '\0' ? absl::StrCat(out_dir, "/", VersionName(config)) : out_dir + dir;
    BEVEL_RETURN_IF_ERROR(RemoveStaleTemporaries(path).status());
  }
  if (config.write_points()) {
    BEVEL_RETURN_IF_ERROR(MakeDirectories(absl::StrCat(out_dir, "/samples/LIDAR_TOP")));
    BEVEL_RETURN_IF_ERROR(MakeDirectories(absl::StrCat(out_dir, "/sweeps/LIDAR_TOP")));
  }
  // Workers simulate scenes a few ahead; this thread assembles them in scene order.
  const int N = config.num_scenes();
  OrderedParallelMap<SceneSim> scenes(
      N, config.num_threads(), 2 * static_cast<size_t>(config.num_threads()),
      [&](size_t s, int) { return SimulateScene(config, static_cast<int>(s), out_dir); });
  TableAssembler tables(config, out_dir);
  const auto start = std::chrono::steady_clock::now();
  for (int s = 0; s < N; ++s) {
    const SceneSim sim = scenes.Next();
    if (!sim.status.ok()) return Annotate(sim.status, absl::StrCat("synthetic scene ", s + 1));
    tables.AddScene(s, sim);
    if (progress) {
      const double elapsed =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      progress(
          s + 1, N,
          absl::StrFormat("%s: %d vehicles, %.1f M lidar points, %.1f s; %.0f s elapsed, "
                          "about %.0f s left",
                          sim.world.scene_name, sim.world.vehicles.size(), 1e-6 * sim.lidar_points,
                          sim.seconds, elapsed, elapsed / (s + 1) * (N - s - 1)));
    }
  }
  return tables.Write();
}

}  // namespace

absl::StatusOr<GenerationReport> GenerateDataset(const SyntheticConfig& config,
                                                 const std::string& out_dir,
                                                 const ProgressFn& progress) {
  BEVEL_RETURN_IF_ERROR(ValidateConfig(config));
  // A new dataroot is generated whole into a staging sibling, put in place at the end: a failed
  // or killed generation leaves no dataroot (a killed one's staging is removed by the next).
  // Into an existing dataroot (other versions beside it) only the version folder is staged;
  // the point files it finished are whole, and a rerun writes them again with the same bytes.
  BEVEL_RETURN_IF_ERROR(RemoveStaleTemporaries(out_dir).status());
  if (FileExists(out_dir)) return GenerateInto(config, out_dir, progress);
  BEVEL_ASSIGN_OR_RETURN(StagedDirectory staged, StagedDirectory::Begin(out_dir, /*empty=*/true));
  BEVEL_ASSIGN_OR_RETURN(GenerationReport report, GenerateInto(config, staged.path(), progress));
  BEVEL_RETURN_IF_ERROR(staged.Commit());
  report.dataroot = out_dir;
  return report;
}

absl::StatusOr<std::string> EnsureDataset(const std::string& preset, uint64_t seed,
                                          const std::string& out_dir) {
  BEVEL_ASSIGN_OR_RETURN(SyntheticConfig config, PresetConfig(preset, seed));
  const std::string version = VersionName(config);
  // synthetic.textproto is written last.
  if (!FileExists(absl::StrCat(out_dir, "/", version, "/synthetic.textproto"))) {
    BEVEL_RETURN_IF_ERROR(GenerateDataset(config, out_dir).status());
  }
  return version;
}

}  // namespace bevel::synthetic
