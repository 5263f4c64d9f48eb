// The nuScenes v1.0 schema, written once: for each of the 13 tables, its fields in the order the
// devkit's files hold them, each with its JSON name, the record member it fills, its kind,
// whether a record must have it, and, for a link, the table it names, the index it resolves
// into and how the loader finds it fast. The reader (nuscenes.cc), the link resolver
// (nuscenes.cc) and the writer (table_writer.cc) are all driven by these descriptors, so that a
// field is added or changed in one place.
#ifndef BEVEL_DATASETS_NUSCENES_SCHEMA_H_
#define BEVEL_DATASETS_NUSCENES_SCHEMA_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "datasets/nuscenes/tables.h"

namespace bevel::nuscenes::schema {

enum class TableId : uint8_t {
  kCategory,
  kAttribute,
  kVisibility,
  kInstance,
  kSensor,
  kCalibratedSensor,
  kEgoPose,
  kLog,
  kScene,
  kSample,
  kSampleData,
  kSampleAnnotation,
  kMap,
  kNone,  // not a link
};
inline constexpr int kNumTables = 13;
inline constexpr std::array<const char*, kNumTables> kTableNames = {
    "category",          "attribute",         "visibility", "instance", "sensor",
    "calibrated_sensor", "ego_pose",          "log",        "scene",    "sample",
    "sample_data",       "sample_annotation", "map"};
inline constexpr const char* TableName(TableId id) { return kTableNames[static_cast<int>(id)]; }

enum class Kind : uint8_t {
  kOwnToken,       // the record's own token (Token)
  kToken,          // a link to another record (Token; resolved into `index`)
  kString,         // std::string
  kFilename,       // absl::string_view into the loader's string storage
  kInt32,          // int32_t
  kOptionalInt32,  // int32_t; JSON null reads as 0 (camera-only sizes)
  kInt64,          // int64_t
  kBool,           // bool
  kVec3,           // std::array<double, 3>
  kQuaternion,     // std::array<double, 4>, w x y z
  kTokenList,      // std::vector<Token>, not resolved
  kAttributeList,  // attribute tokens, held as indices into the attribute table
  kIntrinsic,      // CalibratedSensor's 3 x 3 camera matrix, [] for other sensors
  kFileformat,     // written only: "jpg" or "pcd", from the record's filename
};

// How the loader finds a link's record before it falls back to the token index.
enum class Hint : uint8_t {
  kNone,
  kPrevious,  // the record the previous record's same link named (runs of one sample)
  kOwnIndex,  // the target record at this record's index, when its token is this record's own
              // (ego_pose[i] for sample_data[i]); misses are looked up in batches
  kChain,     // prev/next within chains grouped by `group` (see ResolveChains)
};

template <typename R>
struct Field {
  const char* name = "";
  Kind kind = Kind::kString;
  bool required = true;
  // The member the field fills; only the one of its kind is set.
  Token R::*token = nullptr;
  std::string R::*text = nullptr;
  absl::string_view R::*view = nullptr;
  int32_t R::*i32 = nullptr;
  int64_t R::*i64 = nullptr;
  bool R::*flag = nullptr;
  Vec3 R::*vec3 = nullptr;
  QuaternionWxyz R::*quaternion = nullptr;
  std::vector<Token> R::*tokens = nullptr;
  absl::InlinedVector<int32_t, 2> R::*indices = nullptr;
  // Links: the table named, the index the token resolves into, whether it may be empty.
  TableId target = TableId::kNone;
  int32_t R::*index = nullptr;
  bool nullable = false;
  Hint hint = Hint::kNone;
  int32_t R::*group = nullptr;  // kChain: the resolved link that groups the chains
  TableId group_table = TableId::kNone;

  constexpr bool is_link() const { return kind == Kind::kToken; }
};

// A field of `kind` whose value is `member`, kept in the descriptor's `slot`.
template <typename R, typename M>
constexpr Field<R> Of(const char* name, Kind kind, M R::*Field<R>::*slot, M R::*member,
                      bool required = true) {
  Field<R> f;
  f.name = name;
  f.kind = kind;
  f.required = required;
  f.*slot = member;
  return f;
}

// Field makers, so that each schema line reads as what it is.
template <typename R>
constexpr Field<R> OwnToken(Token R::*m) {
  return Of("token", Kind::kOwnToken, &Field<R>::token, m);
}
template <typename R>
constexpr Field<R> Link(const char* name, Token R::*m, TableId target, int32_t R::*index,
                        Hint hint = Hint::kNone, bool nullable = false) {
  Field<R> f = Of(name, Kind::kToken, &Field<R>::token, m);
  f.target = target;
  f.index = index;
  f.hint = hint;
  f.nullable = nullable;
  return f;
}
// prev or next: empty at a chain's end.
template <typename R>
constexpr Field<R> ChainLink(const char* name, Token R::*m, TableId own, int32_t R::*index,
                             int32_t R::*group, TableId group_table) {
  Field<R> f = Link(name, m, own, index, Hint::kChain, /*nullable=*/true);
  f.group = group;
  f.group_table = group_table;
  return f;
}
template <typename R>
constexpr Field<R> Text(const char* name, std::string R::*m, bool required = true) {
  return Of(name, Kind::kString, &Field<R>::text, m, required);
}
// kInt32, or kOptionalInt32 (not required).
template <typename R>
constexpr Field<R> Int32(const char* name, int32_t R::*m, Kind kind = Kind::kInt32) {
  return Of(name, kind, &Field<R>::i32, m, kind == Kind::kInt32);
}
// A field bevel derives or keeps outside the record's members (attribute_tokens,
// camera_intrinsic, fileformat): the reader and the writer handle its kind.
template <typename R>
constexpr Field<R> Special(const char* name, Kind kind, bool required = true) {
  Field<R> f;
  f.name = name;
  f.kind = kind;
  f.required = required;
  return f;
}

template <typename R>
struct Schema;

template <>
struct Schema<Category> {
  static constexpr TableId kId = TableId::kCategory;
  static constexpr auto kTable = &Tables::category;
  static constexpr std::array<Field<Category>, 3> kFields = {
      OwnToken(&Category::token), Text("name", &Category::name),
      Text("description", &Category::description, false)};
};

template <>
struct Schema<Attribute> {
  static constexpr TableId kId = TableId::kAttribute;
  static constexpr auto kTable = &Tables::attribute;
  static constexpr std::array<Field<Attribute>, 3> kFields = {
      OwnToken(&Attribute::token), Text("name", &Attribute::name),
      Text("description", &Attribute::description, false)};
};

template <>
struct Schema<Visibility> {
  static constexpr TableId kId = TableId::kVisibility;
  static constexpr auto kTable = &Tables::visibility;
  static constexpr std::array<Field<Visibility>, 3> kFields = {
      Text("description", &Visibility::description, false), OwnToken(&Visibility::token),
      Text("level", &Visibility::level)};
};

template <>
struct Schema<Instance> {
  static constexpr TableId kId = TableId::kInstance;
  static constexpr auto kTable = &Tables::instance;
  static constexpr std::array<Field<Instance>, 5> kFields = {
      OwnToken(&Instance::token),
      Link("category_token", &Instance::category_token, TableId::kCategory, &Instance::category),
      Int32("nbr_annotations", &Instance::nbr_annotations),
      Link("first_annotation_token", &Instance::first_annotation_token, TableId::kSampleAnnotation,
           &Instance::first_annotation),
      Link("last_annotation_token", &Instance::last_annotation_token, TableId::kSampleAnnotation,
           &Instance::last_annotation)};
};

template <>
struct Schema<Sensor> {
  static constexpr TableId kId = TableId::kSensor;
  static constexpr auto kTable = &Tables::sensor;
  static constexpr std::array<Field<Sensor>, 3> kFields = {OwnToken(&Sensor::token),
                                                           Text("channel", &Sensor::channel),
                                                           Text("modality", &Sensor::modality)};
};

template <>
struct Schema<CalibratedSensor> {
  static constexpr TableId kId = TableId::kCalibratedSensor;
  static constexpr auto kTable = &Tables::calibrated_sensor;
  static constexpr std::array<Field<CalibratedSensor>, 5> kFields = {
      OwnToken(&CalibratedSensor::token),
      Link("sensor_token", &CalibratedSensor::sensor_token, TableId::kSensor,
           &CalibratedSensor::sensor),
      Of("translation", Kind::kVec3, &Field<CalibratedSensor>::vec3,
         &CalibratedSensor::translation),
      Of("rotation", Kind::kQuaternion, &Field<CalibratedSensor>::quaternion,
         &CalibratedSensor::rotation),
      Special<CalibratedSensor>("camera_intrinsic", Kind::kIntrinsic)};
};

template <>
struct Schema<EgoPose> {
  static constexpr TableId kId = TableId::kEgoPose;
  static constexpr auto kTable = &Tables::ego_pose;
  static constexpr std::array<Field<EgoPose>, 4> kFields = {
      OwnToken(&EgoPose::token),
      Of("timestamp", Kind::kInt64, &Field<EgoPose>::i64, &EgoPose::timestamp_us),
      Of("rotation", Kind::kQuaternion, &Field<EgoPose>::quaternion, &EgoPose::rotation),
      Of("translation", Kind::kVec3, &Field<EgoPose>::vec3, &EgoPose::translation)};
};

template <>
struct Schema<Log> {
  static constexpr TableId kId = TableId::kLog;
  static constexpr auto kTable = &Tables::log;
  static constexpr std::array<Field<Log>, 5> kFields = {
      OwnToken(&Log::token), Text("logfile", &Log::logfile), Text("vehicle", &Log::vehicle),
      Text("date_captured", &Log::date_captured), Text("location", &Log::location)};
};

template <>
struct Schema<Scene> {
  static constexpr TableId kId = TableId::kScene;
  static constexpr auto kTable = &Tables::scene;
  static constexpr std::array<Field<Scene>, 7> kFields = {
      OwnToken(&Scene::token),
      Link("log_token", &Scene::log_token, TableId::kLog, &Scene::log),
      Int32("nbr_samples", &Scene::nbr_samples),
      Link("first_sample_token", &Scene::first_sample_token, TableId::kSample,
           &Scene::first_sample),
      Link("last_sample_token", &Scene::last_sample_token, TableId::kSample, &Scene::last_sample),
      Text("name", &Scene::name),
      Text("description", &Scene::description, false)};
};

template <>
struct Schema<Sample> {
  static constexpr TableId kId = TableId::kSample;
  static constexpr auto kTable = &Tables::sample;
  static constexpr std::array<Field<Sample>, 5> kFields = {
      OwnToken(&Sample::token),
      Of("timestamp", Kind::kInt64, &Field<Sample>::i64, &Sample::timestamp_us),
      ChainLink("prev", &Sample::prev_token, kId, &Sample::prev, &Sample::scene, TableId::kScene),
      ChainLink("next", &Sample::next_token, kId, &Sample::next, &Sample::scene, TableId::kScene),
      Link("scene_token", &Sample::scene_token, TableId::kScene, &Sample::scene)};
};

template <>
struct Schema<SampleData> {
  static constexpr TableId kId = TableId::kSampleData;
  static constexpr auto kTable = &Tables::sample_data;
  static constexpr std::array<Field<SampleData>, 12> kFields = {
      OwnToken(&SampleData::token),
      Link("sample_token", &SampleData::sample_token, TableId::kSample, &SampleData::sample,
           Hint::kPrevious),
      Link("ego_pose_token", &SampleData::ego_pose_token, TableId::kEgoPose, &SampleData::ego_pose,
           Hint::kOwnIndex),
      Link("calibrated_sensor_token", &SampleData::calibrated_sensor_token,
           TableId::kCalibratedSensor, &SampleData::calibrated_sensor, Hint::kPrevious),
      Of("timestamp", Kind::kInt64, &Field<SampleData>::i64, &SampleData::timestamp_us),
      Special<SampleData>("fileformat", Kind::kFileformat, false),
      Of("is_key_frame", Kind::kBool, &Field<SampleData>::flag, &SampleData::is_key_frame),
      Int32("height", &SampleData::height, Kind::kOptionalInt32),
      Int32("width", &SampleData::width, Kind::kOptionalInt32),
      Of("filename", Kind::kFilename, &Field<SampleData>::view, &SampleData::filename),
      ChainLink("prev", &SampleData::prev_token, kId, &SampleData::prev,
                &SampleData::calibrated_sensor, TableId::kCalibratedSensor),
      ChainLink("next", &SampleData::next_token, kId, &SampleData::next,
                &SampleData::calibrated_sensor, TableId::kCalibratedSensor)};
};

template <>
struct Schema<SampleAnnotation> {
  static constexpr TableId kId = TableId::kSampleAnnotation;
  static constexpr auto kTable = &Tables::sample_annotation;
  static constexpr std::array<Field<SampleAnnotation>, 12> kFields = {
      OwnToken(&SampleAnnotation::token),
      Link("sample_token", &SampleAnnotation::sample_token, TableId::kSample,
           &SampleAnnotation::sample, Hint::kPrevious),
      Link("instance_token", &SampleAnnotation::instance_token, TableId::kInstance,
           &SampleAnnotation::instance),
      Link("visibility_token", &SampleAnnotation::visibility_token, TableId::kVisibility,
           &SampleAnnotation::visibility, Hint::kNone, /*nullable=*/true),
      Special<SampleAnnotation>("attribute_tokens", Kind::kAttributeList),
      Of("translation", Kind::kVec3, &Field<SampleAnnotation>::vec3,
         &SampleAnnotation::translation),
      Of("size", Kind::kVec3, &Field<SampleAnnotation>::vec3, &SampleAnnotation::size_wlh),
      Of("rotation", Kind::kQuaternion, &Field<SampleAnnotation>::quaternion,
         &SampleAnnotation::rotation),
      ChainLink("prev", &SampleAnnotation::prev_token, kId, &SampleAnnotation::prev,
                &SampleAnnotation::instance, TableId::kInstance),
      ChainLink("next", &SampleAnnotation::next_token, kId, &SampleAnnotation::next,
                &SampleAnnotation::instance, TableId::kInstance),
      Int32("num_lidar_pts", &SampleAnnotation::num_lidar_pts),
      Int32("num_radar_pts", &SampleAnnotation::num_radar_pts)};
};

template <>
struct Schema<Map> {
  static constexpr TableId kId = TableId::kMap;
  static constexpr auto kTable = &Tables::map;
  static constexpr std::array<Field<Map>, 4> kFields = {
      Text("category", &Map::category), OwnToken(&Map::token), Text("filename", &Map::filename),
      Of("log_tokens", Kind::kTokenList, &Field<Map>::tokens, &Map::log_tokens)};
};

constexpr bool SameName(const char* a, const char* b) {
  while (*a != '\0' && *a == *b) ++a, ++b;
  return *a == *b;
}

// The JSON names of R's fields, in schema order.
template <typename R>
constexpr auto FieldNames() {
  constexpr auto& fields = Schema<R>::kFields;
  std::array<const char*, fields.size()> names{};
  for (size_t i = 0; i < fields.size(); ++i) names[i] = fields[i].name;
  return names;
}

// Bit i set when a record must have field i.
template <typename R>
constexpr uint32_t RequiredMask() {
  static_assert(Schema<R>::kFields.size() <= 32, "required fields are a 32-bit mask");
  uint32_t mask = 0;
  for (size_t i = 0; i < Schema<R>::kFields.size(); ++i) {
    if (Schema<R>::kFields[i].required) mask |= 1u << i;
  }
  return mask;
}

// The index of R's chain link `name` ("prev" or "next"), or -1.
template <typename R>
constexpr int ChainField(const char* name) {
  for (size_t i = 0; i < Schema<R>::kFields.size(); ++i) {
    const auto& f = Schema<R>::kFields[i];
    if (f.hint == Hint::kChain && SameName(f.name, name)) return static_cast<int>(i);
  }
  return -1;
}

template <typename R>
constexpr bool HasLinks() {
  for (const auto& f : Schema<R>::kFields) {
    if (f.is_link()) return true;
  }
  return false;
}

// Calls fn(records, Schema<R>{}) for table `id` of `tables`.
template <typename TablesT, typename Fn>
decltype(auto) VisitTable(TablesT& tables, TableId id, Fn&& fn) {
  switch (id) {
    case TableId::kCategory:
      return fn(tables.category, Schema<Category>{});
    case TableId::kAttribute:
      return fn(tables.attribute, Schema<Attribute>{});
    case TableId::kVisibility:
      return fn(tables.visibility, Schema<Visibility>{});
    case TableId::kInstance:
      return fn(tables.instance, Schema<Instance>{});
    case TableId::kSensor:
      return fn(tables.sensor, Schema<Sensor>{});
    case TableId::kCalibratedSensor:
      return fn(tables.calibrated_sensor, Schema<CalibratedSensor>{});
    case TableId::kEgoPose:
      return fn(tables.ego_pose, Schema<EgoPose>{});
    case TableId::kLog:
      return fn(tables.log, Schema<Log>{});
    case TableId::kScene:
      return fn(tables.scene, Schema<Scene>{});
    case TableId::kSample:
      return fn(tables.sample, Schema<Sample>{});
    case TableId::kSampleData:
      return fn(tables.sample_data, Schema<SampleData>{});
    case TableId::kSampleAnnotation:
      return fn(tables.sample_annotation, Schema<SampleAnnotation>{});
    case TableId::kMap:
    case TableId::kNone:
      break;
  }
  return fn(tables.map, Schema<Map>{});
}

// Calls fn(records, Schema<R>{}) for every table, in kTableNames order.
template <typename TablesT, typename Fn>
void ForEachTable(TablesT& tables, Fn&& fn) {
  for (int id = 0; id < kNumTables; ++id) VisitTable(tables, static_cast<TableId>(id), fn);
}

}  // namespace bevel::nuscenes::schema

#endif  // BEVEL_DATASETS_NUSCENES_SCHEMA_H_
