// Builds a consistent set of nuScenes tables record by record: fresh tokens, prev/next chains,
// scene and instance bookkeeping, the standard taxonomy and a nuScenes-like sensor rig. The
// synthetic world writes its dataroot with it, and the tests make their small datasets with it.
//
//   DatasetBuilder b(/*token_seed=*/1);
//   b.AddStandardTaxonomy();
//   int32_t log = b.AddLog("synthetic-town", "log-0");
//   b.AddMap("semantic_prior", "maps/synthetic.png", {log});
//   DatasetBuilder::Rig rig = b.AddNuScenesRig();
//   int32_t scene = b.AddScene("synthetic-0001", "", log);
//   int32_t s0 = b.AddSample(scene, 1'000'000);
//   b.AddSampleData(s0, rig.lidar, 1'000'000, pose, true, "samples/LIDAR_TOP/x.pcd.bin");
//   BEVEL_RETURN_IF_ERROR(b.Write(dataroot, "v1.0-synthetic-tiny"));
#ifndef BEVEL_DATASETS_NUSCENES_DATASET_BUILDER_H_
#define BEVEL_DATASETS_NUSCENES_DATASET_BUILDER_H_

#include <array>
#include <cstdint>
#include <deque>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "base/geometry/box.h"
#include "base/geometry/rigid_transform.h"
#include "datasets/nuscenes/tables.h"

namespace bevel::nuscenes {

class DatasetBuilder {
 public:
  // Tokens are a deterministic function of `token_seed` and the order of creation.
  explicit DatasetBuilder(uint64_t token_seed);

  Token NewToken();

  // nuScenes' categories (vehicle.car, human.pedestrian.adult, ...), its 8 attributes and the
  // 4 visibility levels.
  void AddStandardTaxonomy();
  int32_t AddCategory(const std::string& name);
  int32_t AddAttribute(const std::string& name);
  int32_t FindCategory(const std::string& name) const;
  int32_t FindAttribute(const std::string& name) const;

  int32_t AddLog(const std::string& location, const std::string& logfile);
  // The file is written by Write() (a tiny PNG: the devkit checks it exists, not its content).
  int32_t AddMap(const std::string& category, const std::string& filename,
                 const std::vector<int32_t>& logs);

  int32_t AddSensor(const std::string& channel, const std::string& modality);
  // `intrinsic` is for cameras only.
  int32_t AddCalibratedSensor(int32_t sensor, const geometry::RigidTransform& T_ego_from_sensor,
                              const Eigen::Matrix3d* intrinsic = nullptr);

  // A LIDAR_TOP like nuScenes' (1.84 m up, turned by -90 degrees about z) and the six
  // cameras, 1600 x 900, looking out at their nuScenes headings.
  struct Rig {
    int32_t lidar = kNone;
    std::array<int32_t, 6> cameras{};  // in labels.h's kCameraChannels order
    int32_t image_width = 1600;
    int32_t image_height = 900;
  };
  Rig AddNuScenesRig();

  int32_t AddScene(const std::string& name, const std::string& description, int32_t log);
  // Appends a keyframe to `scene` and links it after the scene's last sample.
  int32_t AddSample(int32_t scene, int64_t timestamp_us);
  // Adds a sample_data and its ego_pose (same token), linked after the last sample_data of the
  // same channel in the same scene. `sample` is the keyframe it belongs to (for sweeps, a
  // nearby keyframe). `filename` is relative to the dataroot.
  int32_t AddSampleData(int32_t sample, int32_t calibrated_sensor, int64_t timestamp_us,
                        const geometry::RigidTransform& T_global_from_ego, bool is_key_frame,
                        const std::string& filename, int32_t width = 0, int32_t height = 0);

  int32_t AddInstance(const std::string& category);
  // Appends an annotation to `instance`'s chain. `visibility_level` 1..4.
  int32_t AddAnnotation(int32_t instance, int32_t sample, const geometry::Box3d& box_global,
                        int visibility_level, const std::vector<std::string>& attributes,
                        int32_t num_lidar_pts = 0);

  Tables& tables() { return tables_; }
  const Tables& tables() const { return tables_; }

  // Writes the 13 tables into <dataroot>/<version>/ and the map files.
  absl::Status Write(const std::string& dataroot, const std::string& version) const;

 private:
  uint64_t token_seed_;
  uint64_t token_counter_ = 0;
  Tables tables_;
  std::deque<std::string> filenames_;  // storage for SampleData::filename
  absl::flat_hash_map<std::string, int32_t> category_by_name_;
  absl::flat_hash_map<std::string, int32_t> attribute_by_name_;
  std::vector<int32_t> scene_last_sample_;
  // (scene, channel sensor) -> last sample_data.
  std::map<std::pair<int32_t, int32_t>, int32_t> last_sample_data_;
  std::vector<int32_t> instance_last_annotation_;
};

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_DATASET_BUILDER_H_
