#include "datasets/nuscenes/table_writer.h"

#include <type_traits>
#include <vector>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/schema.h"

namespace bevel::nuscenes {
namespace {

Json TokenJson(const Token& token) { return token.ToString(); }

// One field of a record as its descriptor says.
template <typename R>
Json FieldJson(const schema::Field<R>& f, const R& r, const Tables& tables) {
  using schema::Kind;
  switch (f.kind) {
    case Kind::kOwnToken:
    case Kind::kToken:
      return TokenJson(r.*f.token);
    case Kind::kString:
      return r.*f.text;
    case Kind::kFilename:
      return std::string(r.*f.view);
    case Kind::kInt32:
    case Kind::kOptionalInt32:
      return r.*f.i32;
    case Kind::kInt64:
      return r.*f.i64;
    case Kind::kBool:
      return r.*f.flag;
    case Kind::kVec3:
      return r.*f.vec3;
    case Kind::kQuaternion:
      return r.*f.quaternion;
    case Kind::kTokenList: {
      Json list = Json::array();
      for (const Token& t : r.*f.tokens) list.push_back(TokenJson(t));
      return list;
    }
    case Kind::kAttributeList:
      if constexpr (std::is_same_v<R, SampleAnnotation>) {
        Json list = Json::array();
        for (int32_t a : r.attributes) list.push_back(TokenJson(tables.attribute[a].token));
        return list;
      }
      break;
    case Kind::kIntrinsic:
      if constexpr (std::is_same_v<R, CalibratedSensor>) {
        Json rows = Json::array();  // [] for non-cameras
        if (!r.has_camera_intrinsic) return rows;
        for (int row = 0; row < 3; ++row) {
          rows.push_back(
              {r.camera_intrinsic(row, 0), r.camera_intrinsic(row, 1), r.camera_intrinsic(row, 2)});
        }
        return rows;
      }
      break;
    case Kind::kFileformat:
      if constexpr (std::is_same_v<R, SampleData>) {
        // The devkit's files say pcd for point clouds and jpg for images.
        const absl::string_view name = r.filename;
        return name.size() >= 4 && name.substr(name.size() - 4) == ".jpg" ? "jpg" : "pcd";
      }
      break;
  }
  return nullptr;
}

// The records of one table, one compact JSON object a line.
template <typename R>
absl::StatusOr<std::string> RecordsJson(const std::vector<R>& records, const Tables& tables) {
  using S = schema::Schema<R>;
  std::string out = "[\n";
  for (size_t i = 0; i < records.size(); ++i) {
    Json record = Json::object();
    for (const schema::Field<R>& f : S::kFields) record[f.name] = FieldJson(f, records[i], tables);
    absl::StatusOr<std::string> text = DumpJson(record, -1);
    if (!text.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(schema::TableName(S::kId), ".json: record ", i,
                                                     " (token ", records[i].token.ToString(),
                                                     "): ", text.status().message()));
    }
    if (i > 0) out += ",\n";
    out += *text;
  }
  out += "\n]\n";
  return out;
}

}  // namespace

absl::StatusOr<std::string> TableJson(const Tables& t, const std::string& table) {
  for (int k = 0; k < schema::kNumTables; ++k) {
    if (table != schema::kTableNames[k]) continue;
    return schema::VisitTable(t, static_cast<schema::TableId>(k),
                              [&](const auto& records, auto) { return RecordsJson(records, t); });
  }
  return absl::InvalidArgumentError(absl::StrCat("no nuScenes table is called ", table));
}

absl::Status WriteTables(const std::string& dataroot, const std::string& version,
                         const Tables& tables) {
  for (const char* table : schema::kTableNames) {
    BEVEL_ASSIGN_OR_RETURN(std::string json, TableJson(tables, table));
    BEVEL_RETURN_IF_ERROR(
        WriteFileAtomically(absl::StrCat(dataroot, "/", version, "/", table, ".json"), json));
  }
  return absl::OkStatus();
}

}  // namespace bevel::nuscenes
