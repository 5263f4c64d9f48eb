#include "datasets/nuscenes/table_writer.h"

#include <charconv>
#include <vector>

#include "absl/strings/str_cat.h"
#include "tools/base/file.h"
#include "tools/base/status_macros.h"

namespace bevel::nuscenes {
namespace {

// A minimal JSON emitter for flat records.
class Json {
 public:
  void BeginArray() {
    out_ += "[\n";
    first_record_ = true;
  }
  void EndArray() { out_ += "\n]\n"; }
  void BeginRecord() {
    out_ += first_record_ ? "{" : ",\n{";
    first_record_ = false;
    first_field_ = true;
  }
  void EndRecord() { out_ += "}"; }

  void Key(const char* key) {
    if (!first_field_) out_ += ", ";
    first_field_ = false;
    out_ += '"';
    out_ += key;
    out_ += "\": ";
  }
  void String(const char* key, absl::string_view value) {
    Key(key);
    Quoted(value);
  }
  void TokenField(const char* key, const Token& token) { String(key, token.ToString()); }
  void Int(const char* key, int64_t value) {
    Key(key);
    absl::StrAppend(&out_, value);
  }
  void Bool(const char* key, bool value) {
    Key(key);
    out_ += value ? "true" : "false";
  }
  void Doubles(const char* key, const double* values, size_t n) {
    Key(key);
    out_ += '[';
    for (size_t i = 0; i < n; ++i) {
      if (i > 0) out_ += ", ";
      Number(values[i]);
    }
    out_ += ']';
  }
  void Tokens(const char* key, const std::vector<Token>& tokens) {
    Key(key);
    out_ += '[';
    for (size_t i = 0; i < tokens.size(); ++i) {
      if (i > 0) out_ += ", ";
      Quoted(tokens[i].ToString());
    }
    out_ += ']';
  }
  void Matrix3(const char* key, const Eigen::Matrix3d& m, bool present) {
    Key(key);
    if (!present) {
      out_ += "[]";
      return;
    }
    out_ += '[';
    for (int r = 0; r < 3; ++r) {
      if (r > 0) out_ += ", ";
      out_ += '[';
      for (int c = 0; c < 3; ++c) {
        if (c > 0) out_ += ", ";
        Number(m(r, c));
      }
      out_ += ']';
    }
    out_ += ']';
  }
  std::string Take() { return std::move(out_); }

 private:
  void Number(double v) {
    char buffer[32];
    auto [end, ec] = std::to_chars(buffer, buffer + sizeof(buffer), v);
    out_.append(buffer, end);
  }
  void Quoted(absl::string_view s) {
    out_ += '"';
    for (char c : s) {
      if (c == '"' || c == '\\') {
        out_ += '\\';
        out_ += c;
      } else if (static_cast<unsigned char>(c) < 0x20) {
        char buffer[8];
        std::snprintf(buffer, sizeof(buffer), "\\u%04x", c);
        out_ += buffer;
      } else {
        out_ += c;
      }
    }
    out_ += '"';
  }
  std::string out_;
  bool first_record_ = true;
  bool first_field_ = true;
};

template <typename Record, typename Fn>
std::string Emit(const std::vector<Record>& records, Fn fields) {
  Json json;
  json.BeginArray();
  for (size_t i = 0; i < records.size(); ++i) {
    json.BeginRecord();
    fields(json, records[i], i);
    json.EndRecord();
  }
  json.EndArray();
  return json.Take();
}

}  // namespace

std::string TableJson(const Tables& t, const std::string& table) {
  if (table == "category") {
    return Emit(t.category, [](Json& j, const Category& r, size_t) {
      j.TokenField("token", r.token);
      j.String("name", r.name);
      j.String("description", "");
    });
  }
  if (table == "attribute") {
    return Emit(t.attribute, [](Json& j, const Attribute& r, size_t) {
      j.TokenField("token", r.token);
      j.String("name", r.name);
      j.String("description", "");
    });
  }
  if (table == "visibility") {
    return Emit(t.visibility, [](Json& j, const Visibility& r, size_t) {
      j.String("description", "");
      j.TokenField("token", r.token);
      j.String("level", r.level);
    });
  }
  if (table == "instance") {
    return Emit(t.instance, [](Json& j, const Instance& r, size_t) {
      j.TokenField("token", r.token);
      j.TokenField("category_token", r.category_token);
      j.Int("nbr_annotations", r.nbr_annotations);
      j.TokenField("first_annotation_token", r.first_annotation_token);
      j.TokenField("last_annotation_token", r.last_annotation_token);
    });
  }
  if (table == "sensor") {
    return Emit(t.sensor, [](Json& j, const Sensor& r, size_t) {
      j.TokenField("token", r.token);
      j.String("channel", r.channel);
      j.String("modality", r.modality);
    });
  }
  if (table == "calibrated_sensor") {
    return Emit(t.calibrated_sensor, [](Json& j, const CalibratedSensor& r, size_t) {
      j.TokenField("token", r.token);
      j.TokenField("sensor_token", r.sensor_token);
      j.Doubles("translation", r.translation.data(), 3);
      j.Doubles("rotation", r.rotation.data(), 4);
      j.Matrix3("camera_intrinsic", r.camera_intrinsic, r.has_camera_intrinsic);
    });
  }
  if (table == "ego_pose") {
    return Emit(t.ego_pose, [](Json& j, const EgoPose& r, size_t) {
      j.TokenField("token", r.token);
      j.Int("timestamp", r.timestamp_us);
      j.Doubles("rotation", r.rotation.data(), 4);
      j.Doubles("translation", r.translation.data(), 3);
    });
  }
  if (table == "log") {
    return Emit(t.log, [](Json& j, const Log& r, size_t) {
      j.TokenField("token", r.token);
      j.String("logfile", r.logfile);
      j.String("vehicle", r.vehicle);
      j.String("date_captured", r.date_captured);
      j.String("location", r.location);
    });
  }
  if (table == "scene") {
    return Emit(t.scene, [](Json& j, const Scene& r, size_t) {
      j.TokenField("token", r.token);
      j.TokenField("log_token", r.log_token);
      j.Int("nbr_samples", r.nbr_samples);
      j.TokenField("first_sample_token", r.first_sample_token);
      j.TokenField("last_sample_token", r.last_sample_token);
      j.String("name", r.name);
      j.String("description", r.description);
    });
  }
  if (table == "sample") {
    return Emit(t.sample, [](Json& j, const Sample& r, size_t) {
      j.TokenField("token", r.token);
      j.Int("timestamp", r.timestamp_us);
      j.TokenField("prev", r.prev_token);
      j.TokenField("next", r.next_token);
      j.TokenField("scene_token", r.scene_token);
    });
  }
  if (table == "sample_data") {
    return Emit(t.sample_data, [](Json& j, const SampleData& r, size_t) {
      j.TokenField("token", r.token);
      j.TokenField("sample_token", r.sample_token);
      j.TokenField("ego_pose_token", r.ego_pose_token);
      j.TokenField("calibrated_sensor_token", r.calibrated_sensor_token);
      j.Int("timestamp", r.timestamp_us);
      // The devkit's files say pcd for point clouds and jpg for images.
      absl::string_view name = r.filename;
      j.String("fileformat",
               name.size() >= 4 && name.substr(name.size() - 4) == ".jpg" ? "jpg" : "pcd");
      j.Bool("is_key_frame", r.is_key_frame);
      j.Int("height", r.height);
      j.Int("width", r.width);
      j.String("filename", r.filename);
      j.TokenField("prev", r.prev_token);
      j.TokenField("next", r.next_token);
    });
  }
  if (table == "sample_annotation") {
    return Emit(t.sample_annotation, [&t](Json& j, const SampleAnnotation& r, size_t) {
      j.TokenField("token", r.token);
      j.TokenField("sample_token", r.sample_token);
      j.TokenField("instance_token", r.instance_token);
      j.TokenField("visibility_token", r.visibility_token);
      std::vector<Token> attribute_tokens;
      for (int32_t a : r.attributes) attribute_tokens.push_back(t.attribute[a].token);
      j.Tokens("attribute_tokens", attribute_tokens);
      j.Doubles("translation", r.translation.data(), 3);
      j.Doubles("size", r.size_wlh.data(), 3);
      j.Doubles("rotation", r.rotation.data(), 4);
      j.TokenField("prev", r.prev_token);
      j.TokenField("next", r.next_token);
      j.Int("num_lidar_pts", r.num_lidar_pts);
      j.Int("num_radar_pts", r.num_radar_pts);
    });
  }
  if (table == "map") {
    return Emit(t.map, [](Json& j, const Map& r, size_t) {
      j.String("category", r.category);
      j.TokenField("token", r.token);
      j.String("filename", r.filename);
      j.Tokens("log_tokens", r.log_tokens);
    });
  }
  return "";
}

absl::Status WriteTables(const std::string& dataroot, const std::string& version,
                         const Tables& tables) {
  for (const char* table :
       {"category", "attribute", "visibility", "instance", "sensor", "calibrated_sensor",
        "ego_pose", "log", "scene", "sample", "sample_data", "sample_annotation", "map"}) {
    BEVEL_RETURN_IF_ERROR(WriteFileAtomically(
        absl::StrCat(dataroot, "/", version, "/", table, ".json"), TableJson(tables, table)));
  }
  return absl::OkStatus();
}

}  // namespace bevel::nuscenes
