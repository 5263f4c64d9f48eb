#include "estimation/tracker_windows.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "absl/strings/str_cat.h"
#include "base/geometry/box.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/labels.h"

namespace bevel::estimation {
namespace {

// The tracked boxes of the class at one keyframe, by tracking id.
using BoxesById = std::map<std::string, const nuscenes::ResultBox*>;

absl::StatusOr<BoxesById> BoxesAt(const nuscenes::Results& tracking, const std::string& sample,
                                  const std::string& tracking_name) {
  BoxesById out;
  auto it = tracking.boxes.find(sample);
  if (it == tracking.boxes.end()) return out;
  for (size_t i = 0; i < it->second.size(); ++i) {
    const nuscenes::ResultBox& b = it->second[i];
    if (b.name != tracking_name) continue;
    if (!out.emplace(b.tracking_id, &b).second) {
      return absl::InvalidArgumentError(absl::StrCat(tracking.source, ": sample ", sample, " box ",
                                                     i, ": tracking_id \"", b.tracking_id,
                                                     "\" given twice"));
    }
  }
  return out;
}

// The devkit's matching at one keyframe: boxes by descending score (file order among equal
// scores) each take the nearest annotation not yet taken, strictly within the threshold.
// Returns the annotation of each box (by tracking id), kNone where none.
std::map<std::string, int32_t> MatchAt(const nuscenes::NuScenes& nusc, int32_t sample,
                                       const BoxesById& boxes, const TrackerWindowConfig& config) {
  std::vector<int32_t> annotations;
  for (int32_t a : nusc.SampleAnnotations(sample)) {
    const nuscenes::SampleAnnotation& ann = nusc.sample_annotations()[a];
    // The devkit drops annotations no LiDAR or radar point falls in.
    if (nusc.CategoryNameOf(ann) != config.category) continue;
    if (ann.num_lidar_pts + ann.num_radar_pts == 0) continue;
    annotations.push_back(a);
  }
  std::vector<const nuscenes::ResultBox*> order;
  for (const auto& [id, b] : boxes) order.push_back(b);
  std::stable_sort(order.begin(), order.end(), [](const auto* a, const auto* b) {
    return a->score > b->score || (a->score == b->score && a < b);
  });
  std::vector<bool> taken(annotations.size(), false);
  std::map<std::string, int32_t> out;
  for (const nuscenes::ResultBox* b : order) {
    int best = -1;
    double best_d = std::numeric_limits<double>::infinity();
    for (size_t j = 0; j < annotations.size(); ++j) {
      if (taken[j]) continue;
      const auto& t = nusc.sample_annotations()[annotations[j]].translation;
      const double d = std::hypot(b->translation[0] - t[0], b->translation[1] - t[1]);
      if (d < config.match_threshold_m && d < best_d) {
        best = static_cast<int>(j);
        best_d = d;
      }
    }
    out[b->tracking_id] = best < 0 ? nuscenes::kNone : annotations[best];
    if (best >= 0) taken[best] = true;
  }
  return out;
}

TrackFrame FrameOf(const nuscenes::ResultBox& r, int64_t timestamp_us, const nuscenes::EgoPose& ego,
                   const nuscenes::EgoPose& reference_ego) {
  geometry::Box3d global;
  global.center_m = {r.translation[0], r.translation[1], r.translation[2]};
  global.size_wlh_m = r.size_wlh;
  global.rotation = r.rotation;
  const geometry::Box3d box = nuscenes::BoxToEgo(global, reference_ego);
  TrackFrame f;
  f.timestamp_us = timestamp_us;
  const Eigen::Vector3d origin(ego.translation[0], ego.translation[1], ego.translation[2]);
  const Eigen::Vector3d reference_origin(reference_ego.translation[0], reference_ego.translation[1],
                                         reference_ego.translation[2]);
  f.ego_xy = nuscenes::VectorToEgo(origin - reference_origin, reference_ego).head<2>();
  f.box = {box.center_m.x(),  box.center_m.y(),  box.center_m.z(), box.size_wlh_m[1],
           box.size_wlh_m[0], box.size_wlh_m[2], box.yaw_rad()};
  f.velocity_mps =
      nuscenes::VectorToEgo({r.velocity[0], r.velocity[1], 0.0}, reference_ego).head<2>();
  return f;
}

// A scene's tracked boxes and reference-channel ego poses at each of its keyframes.
struct SceneKeyframes {
  std::string name;
  std::vector<int32_t> samples;
  std::vector<BoxesById> boxes;
  std::vector<const nuscenes::EgoPose*> egos;
};

absl::StatusOr<SceneKeyframes> SceneKeyframesOf(const nuscenes::NuScenes& nusc,
                                                const nuscenes::Results& tracking,
                                                const std::string& name,
                                                const TrackerWindowConfig& config) {
  const int32_t scene = nusc.FindSceneByName(name);
  if (scene == nuscenes::kNone) {
    return absl::NotFoundError(absl::StrCat("tracker windows: no scene \"", name, "\""));
  }
  SceneKeyframes out;
  out.name = name;
  out.samples = nusc.SceneSamples(scene);
  out.boxes.resize(out.samples.size());
  out.egos.resize(out.samples.size());
  for (size_t j = 0; j < out.samples.size(); ++j) {
    const nuscenes::Sample& s = nusc.samples()[out.samples[j]];
    BEVEL_ASSIGN_OR_RETURN(out.boxes[j],
                           BoxesAt(tracking, s.token.ToString(), config.tracking_name));
    const int32_t sd = nusc.SampleDataOf(out.samples[j], config.reference_channel);
    if (sd == nuscenes::kNone) {
      return absl::NotFoundError(absl::StrCat("scene ", name, ": sample ", s.token.ToString(),
                                              " has no ", config.reference_channel));
    }
    out.egos[j] = &nusc.ego_poses()[nusc.sample_data()[sd].ego_pose];
  }
  return out;
}

// The window of track `id`'s box at keyframe j, matched to annotation a (kNone: unlabelled): the
// track's boxes at
// the consecutive keyframes before it (and, offline, after it), oldest first (at most
// num_frames). Counted in out->summary where it cannot be one.
void AddWindow(const nuscenes::NuScenes& nusc, const SceneKeyframes& scene, size_t j,
               const std::string& id, const nuscenes::ResultBox& final_box, int32_t a,
               const std::string& split, const TrackerWindowConfig& config, int32_t* next_id,
               TrackerWindows* out) {
  const size_t past = static_cast<size_t>(config.num_frames - 1 - config.num_future_frames);
  const size_t future = static_cast<size_t>(config.num_future_frames);
  size_t first = j, last = j;
  while (first > 0 && j - first < past && scene.boxes[first - 1].count(id)) --first;
  while (last + 1 < scene.boxes.size() && last - j < future && scene.boxes[last + 1].count(id)) {
    ++last;
  }
  const bool one_box_without_velocity = last == first && !(std::isfinite(final_box.velocity[0]) &&
                                                           std::isfinite(final_box.velocity[1]));
  if (static_cast<int>(last - first + 1) < config.min_frames || one_box_without_velocity) {
    ++out->summary.short_history;
    return;
  }
  // Unlabelled (a == kNone): NaN, and no annotation read.
  Eigen::Vector3d v_global = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  if (a != nuscenes::kNone) {
    v_global = nuscenes::BoxVelocity(nusc, a, config.max_time_diff_s);
    if (!v_global.allFinite()) {
      ++out->summary.nan_label;
      return;
    }
  }
  const nuscenes::EgoPose& target_ego = *scene.egos[j];
  Track input;  // in the target box's ego frame
  for (size_t k = first; k <= last; ++k) {
    input.push_back(FrameOf(*scene.boxes[k].at(id), nusc.samples()[scene.samples[k]].timestamp_us,
                            *scene.egos[k], target_ego));
  }
  const TrackFrame& target = input[j - first];
  if (std::abs(target.box.x) > config.max_abs_xy_m ||
      std::abs(target.box.y) > config.max_abs_xy_m) {
    ++out->summary.out_of_range;
    return;
  }
  out->summary.shrunk += future > 0 && (j - first < past || last - j < future);
  // The planar velocity, as the window index labels (and the devkit scores) it.
  const Eigen::Vector2d label =
      nuscenes::VectorToEgo({v_global.x(), v_global.y(), 0.0}, target_ego).head<2>();
  nuscenes::Window w;
  w.set_id((*next_id)++);
  w.set_split(split);
  w.set_scene_name(scene.name);
  if (a != nuscenes::kNone) {
    w.set_instance_token(nusc.sample_annotations()[a].instance_token.ToString());
  }
  w.set_label_vx_mps(label.x());
  w.set_label_vy_mps(label.y());
  for (size_t k = first; k <= last; ++k) {
    const nuscenes::Sample& s = nusc.samples()[scene.samples[k]];
    nuscenes::WindowFrame* f = w.add_frames();
    f->set_sample_token(s.token.ToString());
    f->set_timestamp_us(s.timestamp_us);
    if (k == j && a != nuscenes::kNone) {
      f->set_annotation_token(nusc.sample_annotations()[a].token.ToString());
    }
  }
  if (future > 0) w.set_target_frame(static_cast<int>(j - first));
  out->windows.push_back(std::move(w));
  WindowTracks t;
  t.window = &out->windows.back();
  t.truth = input;
  t.input = std::move(input);
  t.label = label;
  t.given_input = true;
  out->tracks.push_back(std::move(t));
  out->track_ids.push_back(id);
}

}  // namespace

absl::StatusOr<TrackerWindows> BuildTrackerWindows(const nuscenes::NuScenes& nusc,
                                                   const nuscenes::Results& tracking,
                                                   const std::vector<std::string>& scenes,
                                                   const std::string& split,
                                                   const TrackerWindowConfig& config) {
  if (!tracking.tracking) {
    return absl::InvalidArgumentError(
        absl::StrCat(tracking.source, ": not a tracking file (no tracking_id)"));
  }
  if (config.num_future_frames < 0 || config.num_future_frames > config.num_frames - 2) {
    return absl::InvalidArgumentError(absl::StrCat("tracker windows: num_future_frames ",
                                                   config.num_future_frames, " outside [0, ",
                                                   config.num_frames - 2, "]"));
  }
  if (config.min_frames < 1 || config.min_frames > config.num_frames) {
    return absl::InvalidArgumentError(absl::StrCat("tracker windows: min_frames ",
                                                   config.min_frames, " outside [1, num_frames ",
                                                   config.num_frames, "]"));
  }
  TrackerWindows out;
  int32_t next_id = config.first_id;
  for (const std::string& name : scenes) {
    BEVEL_ASSIGN_OR_RETURN(const SceneKeyframes scene,
                           SceneKeyframesOf(nusc, tracking, name, config));
    for (size_t j = 0; j < scene.samples.size(); ++j) {
      const std::map<std::string, int32_t> match =
          config.label ? MatchAt(nusc, scene.samples[j], scene.boxes[j], config)
                       : std::map<std::string, int32_t>();
      for (const auto& [id, final_box] : scene.boxes[j]) {
        ++out.summary.boxes;
        const int32_t a = config.label ? match.at(id) : nuscenes::kNone;
        if (config.label && a == nuscenes::kNone) continue;
        ++out.summary.matched;
        AddWindow(nusc, scene, j, id, *final_box, a, split, config, &next_id, &out);
      }
    }
  }
  out.summary.windows = static_cast<int64_t>(out.tracks.size());
  return out;
}

}  // namespace bevel::estimation
