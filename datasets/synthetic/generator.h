// Writes a complete nuScenes-format dataroot from a SyntheticConfig: the 13 tables, the map
// file, LIDAR_TOP .pcd.bin files for every sweep, a split file and the resolved config.
// Scenes are simulated on worker threads; tables are assembled in scene order, so the output
// is byte-identical for a seed whatever the thread count.
//
//   BEVEL_ASSIGN_OR_RETURN(SyntheticConfig config, PresetConfig("mini", /*seed=*/1));
//   BEVEL_ASSIGN_OR_RETURN(GenerationReport report, GenerateDataset(config, "data/synthetic"));
//
// Layout (what the devkit expects, plus two bevel files beside the tables):
//   <out>/v1.0-synthetic-<preset>/{scene,sample,...}.json   the 13 tables
//   <out>/v1.0-synthetic-<preset>/splits.textproto          bevel.nuscenes.SceneSplit
//   <out>/v1.0-synthetic-<preset>/synthetic.textproto       the resolved SyntheticConfig
//   <out>/maps/synthetic.png
//   <out>/samples/LIDAR_TOP/*.pcd.bin, <out>/sweeps/LIDAR_TOP/*.pcd.bin
// Camera (and radar) sample_data records name the file a real dataroot would hold; no image
// or radar file is written for any of them.
#ifndef BEVEL_DATASETS_SYNTHETIC_GENERATOR_H_
#define BEVEL_DATASETS_SYNTHETIC_GENERATOR_H_

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "datasets/synthetic/synthetic.pb.h"

namespace bevel::synthetic {

enum class AgentKind { kVehicle, kPedestrian };
// An annotated agent: World::vehicles[index] or World::pedestrians[index] of scene `scene`.
struct AgentRef {
  int32_t scene = 0;
  AgentKind kind = AgentKind::kVehicle;
  int32_t index = 0;
};

struct GenerationReport {
  std::string dataroot;
  std::string version;
  int64_t samples = 0;
  int64_t sample_data = 0;
  int64_t annotations = 0;
  int64_t lidar_points = 0;
  int64_t rays = 0;
  // Point files of an earlier generation of this preset in the dataroot, not named by the new
  // tables, removed.
  int64_t removed_point_files = 0;
  // instance table index -> its scene, and its vehicle or pedestrian in MakeWorld's World.
  std::vector<AgentRef> instance_agent;
  // category -> its instances in the train, val and test scenes.
  std::map<std::string, std::array<int64_t, 3>> instances_per_category;
};

// Called after each scene with (scenes done, scenes in all, a one-line status).
using ProgressFn = std::function<void(int, int, const std::string&)>;

// Writes the dataset into the dataroot `out_dir`. A new dataroot appears whole or not at all;
// into an existing one, the version folder does. A rerun after a failed or killed generation
// gives the same bytes as an uninterrupted one.
absl::StatusOr<GenerationReport> GenerateDataset(const SyntheticConfig& config,
                                                 const std::string& out_dir,
                                                 const ProgressFn& progress = nullptr);

// The dataroot of `preset` (generated with `seed` into `out_dir` unless a finished generation
// is there, as benchmarks and tests want it): its version name.
absl::StatusOr<std::string> EnsureDataset(const std::string& preset, uint64_t seed,
                                          const std::string& out_dir);

}  // namespace bevel::synthetic

#endif  // BEVEL_DATASETS_SYNTHETIC_GENERATOR_H_
