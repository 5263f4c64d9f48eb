// The official nuScenes scene splits (the devkit's nuscenes/utils/splits.py), built into the
// binary: train 700, val 150, test 150, mini_train 8, mini_val 2 scene names.
#ifndef BEVEL_DATASETS_NUSCENES_SPLITS_H_
#define BEVEL_DATASETS_NUSCENES_SPLITS_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace bevel::nuscenes {

// Scene names of an official split: "train", "val", "test", "mini_train" or "mini_val".
absl::StatusOr<std::vector<std::string>> OfficialSplit(absl::string_view name);

// The official split `scene_name` belongs to among train/val/test, or "" if none (a synthetic
// dataset's scenes are in none and take an explicit split in their config).
std::string OfficialSplitOf(absl::string_view scene_name);

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_SPLITS_H_
