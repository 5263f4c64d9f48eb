// The named sizes of the synthetic dataset: tiny (tests, seconds), mini (the demo) and
// trainval-tables (real trainval's table sizes, no point files: the loader benchmarks).
#ifndef BEVEL_DATASETS_SYNTHETIC_PRESETS_H_
#define BEVEL_DATASETS_SYNTHETIC_PRESETS_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "datasets/synthetic/synthetic.pb.h"

namespace bevel::synthetic {

// The config of a preset, every field explicit; an unknown name is an error listing the known.
absl::StatusOr<SyntheticConfig> PresetConfig(absl::string_view preset, uint64_t seed = 1);

// Checks ranges; errors name the field.
absl::Status ValidateConfig(const SyntheticConfig& config);

// "v1.0-synthetic-<preset>": a version no real nuScenes release uses.
std::string VersionName(const SyntheticConfig& config);

}  // namespace bevel::synthetic

#endif  // BEVEL_DATASETS_SYNTHETIC_PRESETS_H_
