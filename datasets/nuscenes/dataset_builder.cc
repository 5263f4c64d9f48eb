#include "datasets/nuscenes/dataset_builder.h"

#include <png.h>

#include <cmath>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/splitmix.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/table_writer.h"

namespace bevel::nuscenes {

using geometry::RigidTransform;

namespace {

constexpr const char* kCategories[] = {
    "animal",
    "human.pedestrian.adult",
    "human.pedestrian.child",
    "human.pedestrian.construction_worker",
    "human.pedestrian.personal_mobility",
    "human.pedestrian.police_officer",
    "human.pedestrian.stroller",
    "human.pedestrian.wheelchair",
    "movable_object.barrier",
    "movable_object.debris",
    "movable_object.pushable_pullable",
    "movable_object.trafficcone",
    "static_object.bicycle_rack",
    "vehicle.bicycle",
    "vehicle.bus.bendy",
    "vehicle.bus.rigid",
    "vehicle.car",
    "vehicle.construction",
    "vehicle.emergency.ambulance",
    "vehicle.emergency.police",
    "vehicle.motorcycle",
    "vehicle.trailer",
    "vehicle.truck",
};

constexpr const char* kAttributes[] = {
    "vehicle.moving",      "vehicle.stopped",     "vehicle.parked",
    "cycle.with_rider",    "cycle.without_rider", "pedestrian.sitting_lying_down",
    "pedestrian.standing", "pedestrian.moving",
};

}  // namespace

DatasetBuilder::DatasetBuilder(uint64_t token_seed) : token_seed_(SplitMix64(token_seed)) {}

Token DatasetBuilder::NewToken() {
  const uint64_t n = token_counter_++;
  return Token(SplitMix64(token_seed_ ^ SplitMix64(2 * n)),
               SplitMix64(token_seed_ ^ SplitMix64(2 * n + 1)));
}

void DatasetBuilder::AddStandardTaxonomy() {
  for (const char* name : kCategories) AddCategory(name);
  for (const char* name : kAttributes) AddAttribute(name);
  for (int level = 1; level <= 4; ++level) {
    Visibility& v = tables_.visibility.emplace_back();
    v.token = *Token::Parse(std::to_string(level));
    static constexpr const char* kLevels[] = {"v0-40", "v40-60", "v60-80", "v80-100"};
    v.level = kLevels[level - 1];
  }
}

int32_t DatasetBuilder::AddCategory(const std::string& name) {
  Category& c = tables_.category.emplace_back();
  c.token = NewToken();
  c.name = name;
  const int32_t index = static_cast<int32_t>(tables_.category.size() - 1);
  category_by_name_[name] = index;
  return index;
}

int32_t DatasetBuilder::AddAttribute(const std::string& name) {
  Attribute& a = tables_.attribute.emplace_back();
  a.token = NewToken();
  a.name = name;
  const int32_t index = static_cast<int32_t>(tables_.attribute.size() - 1);
  attribute_by_name_[name] = index;
  return index;
}

int32_t DatasetBuilder::FindCategory(const std::string& name) const {
  auto it = category_by_name_.find(name);
  return it == category_by_name_.end() ? kNone : it->second;
}

int32_t DatasetBuilder::FindAttribute(const std::string& name) const {
  auto it = attribute_by_name_.find(name);
  return it == attribute_by_name_.end() ? kNone : it->second;
}

int32_t DatasetBuilder::AddLog(const std::string& location, const std::string& logfile) {
  Log& l = tables_.log.emplace_back();
  l.token = NewToken();
  l.logfile = logfile;
  l.vehicle = "synthetic";
  l.date_captured = "2026-01-01";
  l.location = location;
  return static_cast<int32_t>(tables_.log.size() - 1);
}

int32_t DatasetBuilder::AddMap(const std::string& category, const std::string& filename,
                               const std::vector<int32_t>& logs) {
  Map& m = tables_.map.emplace_back();
  m.token = NewToken();
  m.category = category;
  m.filename = filename;
  for (int32_t log : logs) m.log_tokens.push_back(tables_.log[log].token);
  return static_cast<int32_t>(tables_.map.size() - 1);
}

int32_t DatasetBuilder::AddSensor(const std::string& channel, const std::string& modality) {
  Sensor& s = tables_.sensor.emplace_back();
  s.token = NewToken();
  s.channel = channel;
  s.modality = modality;
  return static_cast<int32_t>(tables_.sensor.size() - 1);
}

int32_t DatasetBuilder::AddCalibratedSensor(int32_t sensor, const RigidTransform& T_ego_from_sensor,
                                            const Eigen::Matrix3d* intrinsic) {
  CalibratedSensor& c = tables_.calibrated_sensor.emplace_back();
  c.token = NewToken();
  c.sensor_token = tables_.sensor[sensor].token;
  c.sensor = sensor;
  c.translation = {T_ego_from_sensor.translation().x(), T_ego_from_sensor.translation().y(),
                   T_ego_from_sensor.translation().z()};
  c.rotation = T_ego_from_sensor.quaternion();
  if (intrinsic != nullptr) {
    c.has_camera_intrinsic = true;
    c.camera_intrinsic = *intrinsic;
  }
  return static_cast<int32_t>(tables_.calibrated_sensor.size() - 1);
}

DatasetBuilder::Rig DatasetBuilder::AddNuScenesRig() {
  Rig rig;
  const int32_t lidar_sensor = AddSensor("LIDAR_TOP", "lidar");
  // nuScenes' LIDAR_TOP: 0.94 m ahead of the rear axle, 1.84 m up, its +x to the ego's right.
  rig.lidar = AddCalibratedSensor(
      lidar_sensor, RigidTransform::FromNuScenes({0.943713, 0.0, 1.84023},
                                                 geometry::QuaternionFromYaw(-M_PI / 2)));
  Eigen::Matrix3d K;
  K << 1266.4, 0.0, 816.3, 0.0, 1266.4, 491.5, 0.0, 0.0, 1.0;
  // Optical frame: x right, y down, z forward. Looking along ego +x, that is:
  Eigen::Matrix3d R_ego_from_optical;
  R_ego_from_optical << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  static constexpr double kYawDeg[6] = {0, 55, -55, 180, 110, -110};
  static constexpr double kMount[6][3] = {{1.70, 0.00, 1.51},  {1.52, 0.49, 1.51},
                                          {1.55, -0.49, 1.52}, {0.03, 0.00, 1.57},
                                          {1.04, 0.72, 1.56},  {1.03, -0.72, 1.56}};
  for (int i = 0; i < 6; ++i) {
    const int32_t sensor = AddSensor(kCameraChannels[i], "camera");
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(kYawDeg[i] * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
        R_ego_from_optical;
    rig.cameras[i] = AddCalibratedSensor(
        sensor, RigidTransform(R, Eigen::Vector3d(kMount[i][0], kMount[i][1], kMount[i][2])), &K);
  }
  return rig;
}

int32_t DatasetBuilder::AddScene(const std::string& name, const std::string& description,
                                 int32_t log) {
  Scene& s = tables_.scene.emplace_back();
  s.token = NewToken();
  s.name = name;
  s.description = description;
  s.log_token = tables_.log[log].token;
  s.log = log;
  scene_last_sample_.push_back(kNone);
  return static_cast<int32_t>(tables_.scene.size() - 1);
}

int32_t DatasetBuilder::AddSample(int32_t scene, int64_t timestamp_us) {
  const int32_t index = static_cast<int32_t>(tables_.sample.size());
  Sample& s = tables_.sample.emplace_back();
  s.token = NewToken();
  s.timestamp_us = timestamp_us;
  s.scene = scene;
  Scene& sc = tables_.scene[scene];
  s.scene_token = sc.token;
  const int32_t prev = scene_last_sample_[scene];
  if (prev != kNone) {
    s.prev = prev;
    s.prev_token = tables_.sample[prev].token;
    tables_.sample[prev].next = index;
    tables_.sample[prev].next_token = s.token;
  } else {
    sc.first_sample = index;
    sc.first_sample_token = s.token;
  }
  sc.last_sample = index;
  sc.last_sample_token = s.token;
  ++sc.nbr_samples;
  scene_last_sample_[scene] = index;
  return index;
}

int32_t DatasetBuilder::AddSampleData(int32_t sample, int32_t calibrated_sensor,
                                      int64_t timestamp_us, const RigidTransform& T_global_from_ego,
                                      bool is_key_frame, const std::string& filename, int32_t width,
                                      int32_t height) {
  const int32_t index = static_cast<int32_t>(tables_.sample_data.size());
  SampleData& sd = tables_.sample_data.emplace_back();
  sd.token = NewToken();
  sd.sample = sample;
  sd.sample_token = tables_.sample[sample].token;
  sd.calibrated_sensor = calibrated_sensor;
  sd.calibrated_sensor_token = tables_.calibrated_sensor[calibrated_sensor].token;
  sd.timestamp_us = timestamp_us;
  sd.is_key_frame = is_key_frame;
  sd.width = width;
  sd.height = height;
  filenames_.push_back(filename);
  sd.filename = filenames_.back();

  EgoPose& pose = tables_.ego_pose.emplace_back();
  pose.token = sd.token;  // nuScenes: an ego_pose shares its sample_data's token
  pose.timestamp_us = timestamp_us;
  pose.translation = {T_global_from_ego.translation().x(), T_global_from_ego.translation().y(),
                      T_global_from_ego.translation().z()};
  pose.rotation = T_global_from_ego.quaternion();
  sd.ego_pose = static_cast<int32_t>(tables_.ego_pose.size() - 1);
  sd.ego_pose_token = pose.token;

  const auto key = std::make_pair(tables_.sample[sample].scene,
                                  tables_.calibrated_sensor[calibrated_sensor].sensor);
  auto it = last_sample_data_.find(key);
  if (it != last_sample_data_.end()) {
    SampleData& prev = tables_.sample_data[it->second];
    prev.next = index;
    prev.next_token = sd.token;
    sd.prev = it->second;
    sd.prev_token = prev.token;
  }
  last_sample_data_[key] = index;
  return index;
}

int32_t DatasetBuilder::AddInstance(const std::string& category) {
  Instance& inst = tables_.instance.emplace_back();
  inst.token = NewToken();
  inst.category = FindCategory(category);
  if (inst.category == kNone) inst.category = AddCategory(category);
  inst.category_token = tables_.category[inst.category].token;
  instance_last_annotation_.push_back(kNone);
  return static_cast<int32_t>(tables_.instance.size() - 1);
}

int32_t DatasetBuilder::AddAnnotation(int32_t instance, int32_t sample,
                                      const geometry::Box3d& box_global, int visibility_level,
                                      const std::vector<std::string>& attributes,
                                      int32_t num_lidar_pts) {
  const int32_t index = static_cast<int32_t>(tables_.sample_annotation.size());
  SampleAnnotation& a = tables_.sample_annotation.emplace_back();
  a.token = NewToken();
  a.sample = sample;
  a.sample_token = tables_.sample[sample].token;
  a.instance = instance;
  Instance& inst = tables_.instance[instance];
  a.instance_token = inst.token;
  a.visibility_token = *Token::Parse(std::to_string(visibility_level));
  for (const std::string& name : attributes) {
    int32_t attribute = FindAttribute(name);
    if (attribute == kNone) attribute = AddAttribute(name);
    a.attributes.push_back(attribute);
  }
  a.translation = {box_global.center_m.x(), box_global.center_m.y(), box_global.center_m.z()};
  a.size_wlh = box_global.size_wlh_m;
  a.rotation = box_global.rotation;
  a.num_lidar_pts = num_lidar_pts;
  const int32_t prev = instance_last_annotation_[instance];
  if (prev != kNone) {
    SampleAnnotation& p = tables_.sample_annotation[prev];
    p.next = index;
    p.next_token = a.token;
    a.prev = prev;
    a.prev_token = p.token;
  } else {
    inst.first_annotation = index;
    inst.first_annotation_token = a.token;
  }
  inst.last_annotation = index;
  inst.last_annotation_token = a.token;
  ++inst.nbr_annotations;
  instance_last_annotation_[instance] = index;
  return index;
}

absl::Status DatasetBuilder::Write(const std::string& dataroot, const std::string& version) const {
  BEVEL_RETURN_IF_ERROR(WriteTables(dataroot, version, tables_));
  for (const Map& map : tables_.map) {
    const std::string path = absl::StrCat(dataroot, "/", map.filename);
    BEVEL_RETURN_IF_ERROR(MakeDirectories(path.substr(0, path.find_last_of('/'))));
    // A 1 x 1 grey PNG.
    png_image image = {};
    image.version = PNG_IMAGE_VERSION;
    image.width = 1;
    image.height = 1;
    image.format = PNG_FORMAT_GRAY;
    const unsigned char pixel = 128;
    // Encoded in memory and written atomically: a killed write leaves no torn map file.
    std::string png(256, '\0');
    png_alloc_size_t bytes = png.size();
    if (png_image_write_to_memory(&image, png.data(), &bytes, 0, &pixel, 0, nullptr) == 0) {
      return absl::InternalError(absl::StrCat(path, ": cannot encode map file: ", image.message));
    }
    png.resize(bytes);
    BEVEL_RETURN_IF_ERROR(WriteFileAtomically(path, png));
  }
  return absl::OkStatus();
}

}  // namespace bevel::nuscenes
