#include "datasets/nuscenes/windows.h"

#include <cmath>
#include <map>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/splits.h"

namespace bevel::nuscenes {

absl::Status ResolveWindowConfig(WindowConfig* config) {
  if (config->cameras().empty()) {
    for (const char* camera : kCameraChannels) config->add_cameras(camera);
  }
  if (config->build_splits().empty()) {
    config->add_build_splits("train");
    config->add_build_splits("val");
  }
  // Make every default explicit, so the resolved config written beside results says it all.
  config->set_num_frames(config->num_frames());
  // Set only for offline windows: a causal config resolves to what it did before the field.
  if (config->num_future_frames() == 0) config->clear_num_future_frames();
  config->set_stride(config->stride());
  config->set_category(config->category());
  config->set_min_speed_mps(config->min_speed_mps());
  config->set_max_speed_mps(config->max_speed_mps());
  config->set_max_distance_m(config->max_distance_m());
  config->set_min_visible_cameras(config->min_visible_cameras());
  config->set_max_time_diff_s(config->max_time_diff_s());
  config->set_reference_channel(config->reference_channel());
  auto bad = [](const char* field, const std::string& why) {
    return absl::InvalidArgumentError(absl::StrCat("WindowConfig.", field, ": ", why));
  };
  if (config->num_frames() < 2 || config->num_frames() > 8) {
    return bad("num_frames", absl::StrCat(config->num_frames(), " is outside 2..8"));
  }
  // At least one keyframe before the target: its online twin needs two frames.
  if (config->num_future_frames() < 0 || config->num_future_frames() > config->num_frames() - 2) {
    return bad("num_future_frames", absl::StrCat(config->num_future_frames(), " is outside 0..",
                                                 config->num_frames() - 2, " (num_frames - 2)"));
  }
  if (config->stride() < 1) return bad("stride", absl::StrCat(config->stride(), " < 1"));
  if (!(config->min_speed_mps() >= 0) || !(config->max_speed_mps() >= config->min_speed_mps())) {
    return bad("min_speed_mps", absl::StrCat("need 0 <= min_speed_mps (", config->min_speed_mps(),
                                             ") <= max_speed_mps (", config->max_speed_mps(), ")"));
  }
  if (!(config->max_distance_m() > 0)) {
    return bad("max_distance_m", absl::StrCat(config->max_distance_m(), " is not positive"));
  }
  if (config->min_visible_cameras() < 0 || config->min_visible_cameras() > config->cameras_size()) {
    return bad("min_visible_cameras",
               absl::StrCat(config->min_visible_cameras(), " is outside 0..",
                            config->cameras_size(), " (the number of cameras)"));
  }
  if (!(config->max_time_diff_s() > 0)) {
    return bad("max_time_diff_s", absl::StrCat(config->max_time_diff_s(), " is not positive"));
  }
  return absl::OkStatus();
}

absl::StatusOr<absl::flat_hash_map<std::string, std::string>> SceneSplits(
    const NuScenes& nusc, const WindowConfig& config) {
  absl::flat_hash_map<std::string, std::string> out;
  std::vector<SplitScenes> splits(config.split().begin(), config.split().end());
  if (splits.empty() && config.has_split_file()) {
    std::string path = config.split_file();
    if (!path.empty() && path[0] != '/') {
      path = absl::StrCat(nusc.dataroot(), "/", nusc.version(), "/", path);
    }
    SceneSplit split;
    BEVEL_RETURN_IF_ERROR(LoadTextProto(path, &split));
    splits.assign(split.splits().begin(), split.splits().end());
  }
  if (!splits.empty()) {
    for (const SplitScenes& split : splits) {
      for (const std::string& scene : split.scenes()) {
        auto [it, inserted] = out.emplace(scene, split.name());
        if (!inserted && it->second != split.name()) {
          return absl::InvalidArgumentError(absl::StrCat("scene ", scene, " is in both split ",
                                                         it->second, " and split ", split.name()));
        }
      }
    }
    return out;
  }
  for (const Scene& scene : nusc.scenes()) {
    std::string split = OfficialSplitOf(scene.name);
    if (!split.empty()) out.emplace(scene.name, std::move(split));
  }
  return out;
}

KeepResult CheckAnnotation(const NuScenes& nusc, int32_t annotation, const WindowConfig& config,
                           Eigen::Vector2d* label_ego_mps) {
  const SampleAnnotation& ann = nusc.sample_annotations()[annotation];
  if (nusc.CategoryNameOf(ann) != config.category()) return KeepResult::kCategory;
  const Eigen::Vector3d v_global = BoxVelocity(nusc, annotation, config.max_time_diff_s());
  if (!v_global.allFinite()) return KeepResult::kNanLabel;
  const double speed_mps = std::hypot(v_global.x(), v_global.y());
  if (speed_mps < config.min_speed_mps() || speed_mps > config.max_speed_mps()) {
    return KeepResult::kSpeed;
  }
  const int32_t ref = nusc.SampleDataOf(ann.sample, config.reference_channel());
  if (ref == kNone) return KeepResult::kDistance;
  const EgoPose& ego = nusc.ego_poses()[nusc.sample_data()[ref].ego_pose];
  const double distance_m =
      std::hypot(ann.translation[0] - ego.translation[0], ann.translation[1] - ego.translation[1]);
  if (distance_m > config.max_distance_m()) return KeepResult::kDistance;
  int visible = 0;
  for (const std::string& camera : config.cameras()) {
    if (visible >= config.min_visible_cameras()) break;
    if (VisibleInCamera(nusc, annotation, camera)) ++visible;
  }
  if (visible < config.min_visible_cameras()) return KeepResult::kVisibility;
  if (label_ego_mps != nullptr) {
    const Eigen::Vector3d v_ego = VectorToEgo(Eigen::Vector3d(v_global.x(), v_global.y(), 0), ego);
    *label_ego_mps = v_ego.head<2>();
  }
  return KeepResult::kKept;
}

namespace {

void CountOutcome(KeepResult result, WindowSummary* summary) {
  switch (result) {
    case KeepResult::kKept:
      summary->set_kept(summary->kept() + 1);
      break;
    case KeepResult::kCategory:
      summary->set_removed_by_category(summary->removed_by_category() + 1);
      break;
    case KeepResult::kNanLabel:
      summary->set_removed_by_nan_label(summary->removed_by_nan_label() + 1);
      break;
    case KeepResult::kSpeed:
      summary->set_removed_by_speed(summary->removed_by_speed() + 1);
      break;
    case KeepResult::kDistance:
      summary->set_removed_by_distance(summary->removed_by_distance() + 1);
      break;
    case KeepResult::kVisibility:
      summary->set_removed_by_visibility(summary->removed_by_visibility() + 1);
      break;
  }
}

// Checks every annotation of a scene (kept[a], labels[a]) and returns the scene's instances
// in order of first appearance.
std::vector<int32_t> CheckSceneAnnotations(const NuScenes& nusc, const WindowConfig& config,
                                           int32_t scene, std::vector<char>* kept,
                                           std::vector<Eigen::Vector2d>* labels,
                                           WindowSummary* summary) {
  std::vector<int32_t> instances;
  absl::flat_hash_set<int32_t> seen_instances;
  for (int32_t sample : nusc.SceneSamples(scene)) {
    for (int32_t a : nusc.SampleAnnotations(sample)) {
      summary->set_annotations(summary->annotations() + 1);
      const KeepResult result = CheckAnnotation(nusc, a, config, &(*labels)[a]);
      if (result == KeepResult::kKept) (*kept)[a] = 1;
      CountOutcome(result, summary);
      const int32_t instance = nusc.sample_annotations()[a].instance;
      if (seen_instances.insert(instance).second) instances.push_back(instance);
    }
  }
  return instances;
}

// The windows of one run of kept annotations at consecutive keyframes, every `stride`; returns
// how many.
int AddRunWindows(const NuScenes& nusc, const WindowConfig& config, const std::string& split,
                  int32_t scene, int32_t instance, const std::vector<int32_t>& run,
                  const std::vector<Eigen::Vector2d>& labels, WindowIndex* index) {
  const int T = config.num_frames();
  int added = 0;
  for (int start = 0; start + T <= static_cast<int>(run.size()); start += config.stride()) {
    Window& w = *index->add_windows();
    w.set_id(index->windows_size() - 1);
    w.set_split(split);
    w.set_scene_name(nusc.scenes()[scene].name);
    w.set_instance_token(nusc.instances()[instance].token.ToString());
    for (int k = 0; k < T; ++k) {
      const SampleAnnotation& ann = nusc.sample_annotations()[run[start + k]];
      WindowFrame& f = *w.add_frames();
      f.set_sample_token(ann.sample_token.ToString());
      f.set_annotation_token(ann.token.ToString());
      f.set_timestamp_us(nusc.samples()[ann.sample].timestamp_us);
    }
    const int target = T - 1 - config.num_future_frames();
    const Eigen::Vector2d& label = labels[run[start + target]];
    w.set_label_vx_mps(label.x());
    w.set_label_vy_mps(label.y());
    if (config.num_future_frames() > 0) w.set_target_frame(target);
    ++added;
  }
  return added;
}

// An instance's windows in a scene: its runs of kept annotations at consecutive keyframes;
// returns how many.
int AddInstanceWindows(const NuScenes& nusc, const WindowConfig& config, const std::string& split,
                       int32_t scene, int32_t instance, const std::vector<char>& kept,
                       const std::vector<Eigen::Vector2d>& labels, WindowIndex* index) {
  std::vector<int32_t> run;
  int added = 0;
  auto flush = [&] {
    added += AddRunWindows(nusc, config, split, scene, instance, run, labels, index);
    run.clear();
  };
  for (int32_t a : nusc.InstanceAnnotations(instance)) {
    const SampleAnnotation& ann = nusc.sample_annotations()[a];
    if (nusc.samples()[ann.sample].scene != scene || !kept[a]) {
      flush();
      continue;
    }
    if (!run.empty() &&
        nusc.samples()[ann.sample].prev != nusc.sample_annotations()[run.back()].sample) {
      flush();
    }
    run.push_back(a);
  }
  flush();
  return added;
}

}  // namespace

absl::StatusOr<WindowIndex> BuildWindows(const NuScenes& nusc, const WindowConfig& config) {
  BEVEL_ASSIGN_OR_RETURN(auto scene_split, SceneSplits(nusc, config));
  const absl::flat_hash_set<std::string> build_splits(config.build_splits().begin(),
                                                      config.build_splits().end());
  WindowIndex index;
  index.set_dataroot(nusc.dataroot());
  index.set_version(nusc.version());
  *index.mutable_config() = config;
  WindowSummary& summary = *index.mutable_summary();
  std::map<std::string, SplitSummary> per_split;
  for (const std::string& split : config.build_splits()) per_split[split].set_split(split);

  std::vector<char> kept(nusc.sample_annotations().size(), 0);
  std::vector<Eigen::Vector2d> labels(nusc.sample_annotations().size());
  for (size_t s = 0; s < nusc.scenes().size(); ++s) {
    const int32_t scene = static_cast<int32_t>(s);
    auto split_it = scene_split.find(nusc.scenes()[scene].name);
    if (split_it == scene_split.end()) {
      summary.set_scenes_outside_splits(summary.scenes_outside_splits() + 1);
      continue;
    }
    if (!build_splits.contains(split_it->second)) continue;
    SplitSummary& split = per_split[split_it->second];
    split.set_scenes(split.scenes() + 1);
    const std::vector<int32_t> instances =
        CheckSceneAnnotations(nusc, config, scene, &kept, &labels, &summary);
    bool scene_has_windows = false;
    for (int32_t instance : instances) {
      const int added =
          AddInstanceWindows(nusc, config, split_it->second, scene, instance, kept, labels, &index);
      split.set_windows(split.windows() + added);
      if (added > 0) {
        split.set_instances(split.instances() + 1);
        scene_has_windows = true;
      }
    }
    if (scene_has_windows) split.set_scenes_with_windows(split.scenes_with_windows() + 1);
  }
  for (auto& [name, split] : per_split) *summary.add_splits() = split;
  return index;
}

std::string WindowSummaryText(const WindowIndex& index) {
  const WindowSummary& s = index.summary();
  std::string out = absl::StrFormat(
      "windows of %d frames%s, %s, from %s/%s\n\n", index.config().num_frames(),
      index.config().num_future_frames() > 0
          ? absl::StrFormat(" (%d past, the target, %d future)",
                            index.config().num_frames() - 1 - index.config().num_future_frames(),
                            index.config().num_future_frames())
          : "",
      index.config().category(), index.dataroot(), index.version());
  absl::StrAppendFormat(&out, "%-12s %8s %18s %10s %8s\n", "split", "scenes", "scenes w/ windows",
                        "instances", "windows");
  for (const SplitSummary& split : s.splits()) {
    absl::StrAppendFormat(&out, "%-12s %8d %18d %10d %8d\n", split.split(), split.scenes(),
                          split.scenes_with_windows(), split.instances(), split.windows());
  }
  absl::StrAppendFormat(&out, "\nannotations in those scenes   %10d\n", s.annotations());
  absl::StrAppendFormat(&out, "  removed by category         %10d  (not %s)\n",
                        s.removed_by_category(), index.config().category());
  absl::StrAppendFormat(&out, "  removed by NaN label        %10d  (box_velocity undefined)\n",
                        s.removed_by_nan_label());
  absl::StrAppendFormat(&out, "  removed by speed            %10d  (outside [%g, %g] m/s)\n",
                        s.removed_by_speed(), index.config().min_speed_mps(),
                        index.config().max_speed_mps());
  absl::StrAppendFormat(&out, "  removed by distance         %10d  (over %g m)\n",
                        s.removed_by_distance(), index.config().max_distance_m());
  absl::StrAppendFormat(&out, "  removed by visibility       %10d  (in fewer than %d cameras)\n",
                        s.removed_by_visibility(), index.config().min_visible_cameras());
  absl::StrAppendFormat(&out, "  kept                        %10d\n", s.kept());
  if (s.scenes_outside_splits() > 0) {
    absl::StrAppendFormat(&out, "\n%d scenes are in no split and were skipped\n",
                          s.scenes_outside_splits());
  }
  return out;
}

absl::Status WriteWindowIndex(const std::string& dir, const WindowIndex& index) {
  std::string bytes;
  if (!index.SerializeToString(&bytes)) {
    return absl::InternalError("cannot serialize the window index");
  }
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(absl::StrCat(dir, "/windows.pb"), bytes));
  return WriteFileAtomically(absl::StrCat(dir, "/windows_summary.txt"), WindowSummaryText(index));
}

absl::StatusOr<WindowIndex> ReadWindowIndex(const std::string& path) {
  BEVEL_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  WindowIndex index;
  if (!index.ParseFromString(bytes)) {
    return absl::DataLossError(absl::StrCat(path, ": not a WindowIndex (truncated or corrupt)"));
  }
  // Every reader indexes frames by the target: a target outside the frames, or a window whose
  // frames after it disagree with the config's, is refused here, naming it.
  const int future = index.config().num_future_frames();
  for (const Window& w : index.windows()) {
    const int target = TargetFrameOf(w);
    if (target < 0 || target >= w.frames_size() || w.frames_size() - 1 - target != future) {
      return absl::DataLossError(
          absl::StrCat(path, ": window ", w.id(), ": target_frame ", target, " of ",
                       w.frames_size(), " frames, where config.num_future_frames is ", future));
    }
  }
  return index;
}

}  // namespace bevel::nuscenes
