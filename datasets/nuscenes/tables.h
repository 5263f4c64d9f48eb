// Typed records of the 13 nuScenes v1.0 tables. Each cross-reference is kept both as the token
// the file holds and as the index of the record it resolves to (kNone for an empty link), so
// that walks through prev/next chains cost no hashing.
#ifndef BEVEL_DATASETS_NUSCENES_TABLES_H_
#define BEVEL_DATASETS_NUSCENES_TABLES_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>
#include "absl/strings/string_view.h"

#include "Eigen/Core"
#include "absl/container/inlined_vector.h"
#include "base/geometry/rigid_transform.h"
#include "datasets/nuscenes/token.h"

namespace bevel::nuscenes {

inline constexpr int32_t kNone = -1;

using Vec3 = std::array<double, 3>;
using geometry::QuaternionWxyz;

struct Category {
  Token token;
  std::string name;
  std::string description;
};

struct Attribute {
  Token token;
  std::string name;
  std::string description;
};

struct Visibility {
  Token token;
  // "v0-40", "v40-60", "v60-80", "v80-100" (tokens "1".."4"): the share of the object visible
  // in the cameras.
  std::string level;
  std::string description;
};

struct Instance {
  Token token;
  Token category_token;
  int32_t category = kNone;
  int32_t nbr_annotations = 0;
  Token first_annotation_token;
  Token last_annotation_token;
  int32_t first_annotation = kNone;
  int32_t last_annotation = kNone;
};

struct Sensor {
  Token token;
  std::string channel;   // e.g. LIDAR_TOP, CAM_FRONT
  std::string modality;  // lidar, camera, radar
};

struct CalibratedSensor {
  Token token;
  Token sensor_token;
  int32_t sensor = kNone;
  Vec3 translation = {0, 0, 0};  // sensor origin in the ego frame, m
  QuaternionWxyz rotation = {1, 0, 0, 0};
  // Cameras only: the 3 x 3 intrinsic matrix. The file holds [] for other sensors.
  bool has_camera_intrinsic = false;
  Eigen::Matrix3d camera_intrinsic = Eigen::Matrix3d::Zero();
};

struct EgoPose {
  Token token;
  int64_t timestamp_us = 0;
  Vec3 translation = {0, 0, 0};  // ego origin in the global frame, m
  QuaternionWxyz rotation = {1, 0, 0, 0};
};

struct Log {
  Token token;
  std::string logfile;
  std::string vehicle;
  std::string date_captured;
  std::string location;
};

struct Scene {
  Token token;
  Token log_token;
  int32_t log = kNone;
  int32_t nbr_samples = 0;
  Token first_sample_token;
  Token last_sample_token;
  int32_t first_sample = kNone;
  int32_t last_sample = kNone;
  std::string name;
  std::string description;
};

struct Sample {
  Token token;
  int64_t timestamp_us = 0;
  Token scene_token;
  Token prev_token;
  Token next_token;
  int32_t scene = kNone;
  int32_t prev = kNone;
  int32_t next = kNone;
};

struct SampleData {
  Token token;
  // For a sweep (is_key_frame false) a nearby keyframe's sample: walk sweeps through prev/next.
  Token sample_token;
  Token ego_pose_token;
  Token calibrated_sensor_token;
  Token prev_token;
  Token next_token;
  int32_t sample = kNone;
  int32_t ego_pose = kNone;
  int32_t calibrated_sensor = kNone;
  int32_t prev = kNone;
  int32_t next = kNone;
  int64_t timestamp_us = 0;
  bool is_key_frame = false;
  // Cameras: image size in pixels; 0 for other sensors.
  int32_t width = 0;
  int32_t height = 0;
  // Relative to the dataroot. Points into the NuScenes object's string storage.
  absl::string_view filename;
};

struct SampleAnnotation {
  Token token;
  Token sample_token;
  Token instance_token;
  Token visibility_token;
  Token prev_token;
  Token next_token;
  int32_t sample = kNone;
  int32_t instance = kNone;
  int32_t visibility = kNone;
  int32_t prev = kNone;
  int32_t next = kNone;
  absl::InlinedVector<int32_t, 2> attributes;
  Vec3 translation = {0, 0, 0};  // box centre, global frame, m
  Vec3 size_wlh = {0, 0, 0};     // width, length, height, m
  QuaternionWxyz rotation = {1, 0, 0, 0};
  int32_t num_lidar_pts = 0;
  int32_t num_radar_pts = 0;
};

struct Map {
  Token token;
  std::vector<Token> log_tokens;
  std::string category;
  std::string filename;
};

// All 13 tables, in file order (schema.h describes their fields). To write them (table_writer.h)
// only the tokens are needed, except for SampleAnnotation::attributes, which index `attribute`. The
// loader fills indices.
struct Tables {
  std::vector<Category> category;
  std::vector<Attribute> attribute;
  std::vector<Visibility> visibility;
  std::vector<Instance> instance;
  std::vector<Sensor> sensor;
  std::vector<CalibratedSensor> calibrated_sensor;
  std::vector<EgoPose> ego_pose;
  std::vector<Log> log;
  std::vector<Scene> scene;
  std::vector<Sample> sample;
  std::vector<SampleData> sample_data;
  std::vector<SampleAnnotation> sample_annotation;
  std::vector<Map> map;
};

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_TABLES_H_
