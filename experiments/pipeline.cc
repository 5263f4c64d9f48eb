#include "experiments/pipeline.h"

#include <cstdio>

#include "absl/strings/str_cat.h"
#include "datasets/nuscenes/windows.h"
#include "datasets/synthetic/generator.h"
#include "datasets/synthetic/presets.h"
#include "tools/base/cli.h"
#include "tools/base/file.h"
#include "tools/base/status_macros.h"
#include "tools/base/textproto.h"

namespace bevel::experiments {

absl::StatusOr<ExperimentConfig> LoadExperimentConfig(const std::string& path,
                                                      const std::string& default_path) {
  ExperimentConfig config;
  BEVEL_RETURN_IF_ERROR(
      LoadTextProto(path.empty() ? default_path : ResolveUserPath(path), &config));
  DataConfig& data = *config.mutable_data();
  data.set_dataroot(ResolveUserPath(data.dataroot()));
  data.set_version(data.version());
  data.set_synthetic_preset(data.synthetic_preset());
  data.set_synthetic_seed(data.synthetic_seed());
  config.set_name(config.name());
  config.set_seed(config.seed());
  BEVEL_RETURN_IF_ERROR(nuscenes::ResolveWindowConfig(config.mutable_windows()));
  return config;
}

absl::StatusOr<std::unique_ptr<nuscenes::NuScenes>> LoadData(const DataConfig& data) {
  const std::string tables = absl::StrCat(data.dataroot(), "/", data.version());
  if (!FileExists(tables)) {
    if (data.synthetic_preset().empty()) {
      return absl::NotFoundError(absl::StrCat(tables,
                                              " does not exist (and the config names no "
                                              "synthetic_preset to generate)"));
    }
    BEVEL_ASSIGN_OR_RETURN(synthetic::SyntheticConfig config,
                           synthetic::PresetConfig(data.synthetic_preset(), data.synthetic_seed()));
    if (synthetic::VersionName(config) != data.version()) {
      return absl::InvalidArgumentError(
          absl::StrCat("DataConfig.version: ", data.version(), " is not what preset ",
                       data.synthetic_preset(), " writes (", synthetic::VersionName(config), ")"));
    }
    std::fprintf(stderr, "generating the synthetic %s dataset into %s\n",
                 data.synthetic_preset().c_str(), data.dataroot().c_str());
    BEVEL_RETURN_IF_ERROR(synthetic::GenerateDataset(
                              config, data.dataroot(),
                              [](int done, int total, const std::string& line) {
                                std::fprintf(stderr, "  [%d/%d] %s\n", done, total, line.c_str());
                              })
                              .status());
  }
  nuscenes::LoadOptions options;
  return nuscenes::NuScenes::Load(data.dataroot(), data.version(), options);
}

absl::StatusOr<nuscenes::WindowIndex> PrepareWindows(const nuscenes::NuScenes& nusc,
                                                     ExperimentConfig* config,
                                                     const std::string& out_dir) {
  BEVEL_ASSIGN_OR_RETURN(nuscenes::WindowIndex index,
                         nuscenes::BuildWindows(nusc, config->windows()));
  BEVEL_RETURN_IF_ERROR(MakeDirectories(out_dir));
  BEVEL_RETURN_IF_ERROR(nuscenes::WriteWindowIndex(out_dir, index));
  return index;
}

}  // namespace bevel::experiments
