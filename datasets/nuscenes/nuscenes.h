// A nuScenes v1.0 dataroot in memory, with the official devkit's semantics and reverse indices.
//
//   BEVEL_ASSIGN_OR_RETURN(std::unique_ptr<NuScenes> nusc,
//                          NuScenes::Load("/data/nuscenes", "v1.0-trainval"));
//   for (int32_t s : nusc->SceneSamples(scene)) {
//     int32_t lidar = nusc->SampleDataOf(s, "LIDAR_TOP");
//     for (int32_t a : nusc->SampleAnnotations(s)) ...
//   }
//
// Loading checks what the devkit needs to open a dataroot (SPEC.md section 2): all 13 tables,
// every token resolving, a non-empty map table covering every log with its files on disk, and
// camera records with image sizes and intrinsics. Any failure is a Status that names the file,
// the record and the field.
//
// With LoadOptions::annotations = false (for tools that must run with no ground truth, on a
// dataroot whose sample_annotation.json was deleted) the loader neither requires nor reads
// sample_annotation.json and instance.json: both tables stay empty, and every index works on
// them (SampleAnnotations(s) is empty, FindInstance finds nothing). The taxonomy tables
// (category, attribute, visibility) are still required and read, as is everything else.
#ifndef BEVEL_DATASETS_NUSCENES_NUSCENES_H_
#define BEVEL_DATASETS_NUSCENES_NUSCENES_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>
#include "absl/strings/string_view.h"

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "datasets/nuscenes/tables.h"
#include "datasets/nuscenes/token.h"
#include "datasets/nuscenes/token_index.h"

namespace bevel::nuscenes {

struct LoadOptions {
  // Tables are parsed concurrently on this many threads (the big three dominate).
  int num_threads = 2;
  // Print one line per table with its size and time to stderr.
  bool verbose = false;
  // Big tables are parsed in chunks of about this many bytes (tests make it small). 4 MiB
  // keeps a chunk and simdjson's index of it in cache; 16 MiB loads trainval 1.5x slower.
  int64_t chunk_bytes = int64_t{4} << 20;
  // Read the ground truth: sample_annotation.json and instance.json. When false, neither file
  // is required nor opened (one that is there, even a malformed one, is ignored), and
  // sample_annotations() and instances() are empty; attribute.json is still required and read,
  // like the other taxonomy tables. For tools that must provably run with no ground truth.
  bool annotations = true;
};

class NuScenes {
 public:
  static absl::StatusOr<std::unique_ptr<NuScenes>> Load(const std::string& dataroot,
                                                        const std::string& version,
                                                        const LoadOptions& options = {});

  const std::string& dataroot() const { return dataroot_; }
  const std::string& version() const { return version_; }
  // Whether sample_annotation and instance were read (LoadOptions::annotations).
  bool annotations_loaded() const { return annotations_loaded_; }

  // All tables, each in file order.
  const Tables& tables() const { return tables_; }
  const std::vector<Category>& categories() const { return tables_.category; }
  const std::vector<Attribute>& attributes() const { return tables_.attribute; }
  const std::vector<Visibility>& visibilities() const { return tables_.visibility; }
  const std::vector<Instance>& instances() const { return tables_.instance; }
  const std::vector<Sensor>& sensors() const { return tables_.sensor; }
  const std::vector<CalibratedSensor>& calibrated_sensors() const {
    return tables_.calibrated_sensor;
  }
  const std::vector<EgoPose>& ego_poses() const { return tables_.ego_pose; }
  const std::vector<Log>& logs() const { return tables_.log; }
  const std::vector<Scene>& scenes() const { return tables_.scene; }
  const std::vector<Sample>& samples() const { return tables_.sample; }
  const std::vector<SampleData>& sample_data() const { return tables_.sample_data; }
  const std::vector<SampleAnnotation>& sample_annotations() const {
    return tables_.sample_annotation;
  }
  const std::vector<Map>& maps() const { return tables_.map; }

  // Token to index within one table (tokens are unique per table, not across tables: an
  // ego_pose shares its sample_data's token). kNone when absent.
  int32_t FindSample(const Token& token) const { return sample_index_.Find(tables_.sample, token); }
  int32_t FindSampleData(const Token& token) const {
    return sample_data_index_.Find(tables_.sample_data, token);
  }
  int32_t FindSampleAnnotation(const Token& token) const {
    return annotation_index_.Find(tables_.sample_annotation, token);
  }
  int32_t FindInstance(const Token& token) const {
    return instance_index_.Find(tables_.instance, token);
  }
  int32_t FindScene(const Token& token) const { return scene_index_.Find(tables_.scene, token); }
  int32_t FindSceneByName(absl::string_view name) const;

  // The devkit's sample['data'][channel]: the keyframe sample_data of `channel` for `sample`,
  // or kNone.
  int32_t SampleDataOf(int32_t sample, absl::string_view channel) const;
  // The devkit's sample['anns'], in the file order of sample_annotation.json.
  absl::Span<const int32_t> SampleAnnotations(int32_t sample) const;
  // A scene's samples from first_sample through next links, in time order.
  std::vector<int32_t> SceneSamples(int32_t scene) const;
  // An instance's annotations from first_annotation through next links.
  std::vector<int32_t> InstanceAnnotations(int32_t instance) const;

  // Derived fields the devkit adds: the sensor channel and modality of a sample_data, the
  // category name of an annotation; and its first attribute's name, "" where it has none (the
  // devkit's evaluation takes at most one).
  const Sensor& SensorOf(const SampleData& sd) const;
  const std::string& CategoryNameOf(const SampleAnnotation& ann) const;
  std::string AttributeNameOf(const SampleAnnotation& ann) const;

  // Absolute path of a sample_data's file.
  std::string PathOf(const SampleData& sd) const;

 private:
  friend class NuScenesLoader;
  NuScenes() = default;

  std::string dataroot_;
  std::string version_;
  bool annotations_loaded_ = true;
  Tables tables_;
  // Owns the bytes SampleData::filename points to.
  std::vector<std::shared_ptr<void>> string_storage_;

  TokenIndex sample_index_;
  TokenIndex sample_data_index_;
  TokenIndex annotation_index_;
  TokenIndex instance_index_;
  TokenIndex scene_index_;

  // sample -> (channel index, sample_data) pairs; channels are few.
  std::vector<std::vector<std::pair<int32_t, int32_t>>> sample_channels_;
  // CSR layout of sample -> annotations.
  std::vector<int32_t> sample_annotation_offsets_;
  std::vector<int32_t> sample_annotation_list_;
};

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_NUSCENES_H_
