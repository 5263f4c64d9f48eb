// Training windows (SPEC.md section 3): an annotation is kept when its category, label speed,
// distance from the ego and camera visibility pass the config's filters; a window is T
// consecutive kept annotations of one instance at consecutive keyframes of one scene, with
// stride 1 by default. Its target (the labelled keyframe) is the last, or num_future_frames
// before the last for offline windows. Window ids follow scene table order, then instance first
// appearance, then window start, so they are stable run to run.
//
//   WindowConfig config;  // defaults from windows.proto
//   BEVEL_RETURN_IF_ERROR(ResolveWindowConfig(&config));
//   BEVEL_ASSIGN_OR_RETURN(WindowIndex index, BuildWindows(*nusc, config));
//   BEVEL_RETURN_IF_ERROR(WriteWindowIndex("runs/prep", index));
#ifndef BEVEL_DATASETS_NUSCENES_WINDOWS_H_
#define BEVEL_DATASETS_NUSCENES_WINDOWS_H_

#include <string>

#include "Eigen/Core"
#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/windows.pb.h"

namespace bevel::nuscenes {

// Fills what proto2 defaults cannot (the six cameras; train and val as build_splits) and
// checks every field's range. Errors name the field.
absl::Status ResolveWindowConfig(WindowConfig* config);

// Scene name -> split name, from the config (see WindowConfig's split fields).
absl::StatusOr<absl::flat_hash_map<std::string, std::string>> SceneSplits(
    const NuScenes& nusc, const WindowConfig& config);

enum class KeepResult { kKept, kCategory, kNanLabel, kSpeed, kDistance, kVisibility };

// Applies the filters to one annotation, in the order above. On kKept, *label_ego_mps (if
// given) is the label: box_velocity's (x, y) rotated into the keyframe's ego frame.
KeepResult CheckAnnotation(const NuScenes& nusc, int32_t annotation, const WindowConfig& config,
                           Eigen::Vector2d* label_ego_mps = nullptr);

// The index in window.frames of its target keyframe (Window.target_frame; the last when absent).
// Callers hold a window from BuildWindows or ReadWindowIndex, which checks it is in range.
inline int TargetFrameOf(const Window& window) {
  return window.has_target_frame() ? window.target_frame() : window.frames_size() - 1;
}

// `config` must be resolved.
absl::StatusOr<WindowIndex> BuildWindows(const NuScenes& nusc, const WindowConfig& config);

// Writes <dir>/windows.pb (binary WindowIndex) and <dir>/windows_summary.txt, atomically.
absl::Status WriteWindowIndex(const std::string& dir, const WindowIndex& index);
absl::StatusOr<WindowIndex> ReadWindowIndex(const std::string& path);

// A table of scenes, instances and windows per split, and what each filter removed.
std::string WindowSummaryText(const WindowIndex& index);

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_WINDOWS_H_
