// Steps shared by the experiment binaries: resolve a config, make sure the data exists
// (generating the synthetic dataset when asked), load it, and build the windows.
#ifndef BEVEL_EXPERIMENTS_PIPELINE_H_
#define BEVEL_EXPERIMENTS_PIPELINE_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/windows.pb.h"
#include "experiments/experiment.pb.h"

namespace bevel::experiments {

// Reads --config (or the built-in default config when `path` is empty) strictly, makes every
// default explicit and resolves relative data paths against the user's directory.
absl::StatusOr<ExperimentConfig> LoadExperimentConfig(const std::string& path,
                                                      const std::string& default_path);

// Generates the synthetic preset into the dataroot when the version folder is absent (and the
// config names a preset), then loads the tables.
absl::StatusOr<std::unique_ptr<nuscenes::NuScenes>> LoadData(const DataConfig& data);

// Windows of the config's splits, written with their summary into `out_dir`.
absl::StatusOr<nuscenes::WindowIndex> PrepareWindows(const nuscenes::NuScenes& nusc,
                                                     ExperimentConfig* config,
                                                     const std::string& out_dir);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_PIPELINE_H_
