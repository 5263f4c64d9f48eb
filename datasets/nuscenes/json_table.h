// Internal to the nuScenes reader: streams one JSON table (an array of objects) with simdjson's
// On-Demand API, so that no DOM of a gigabyte file is ever built. Errors name the file, the
// record (index, and token once read) and the field.
#ifndef BEVEL_DATASETS_NUSCENES_JSON_TABLE_H_
#define BEVEL_DATASETS_NUSCENES_JSON_TABLE_H_

#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>
#include "absl/strings/string_view.h"

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "datasets/nuscenes/token.h"
#include "simdjson.h"
#include "tools/base/status_macros.h"

namespace bevel::nuscenes::internal {

// Append-only storage for many short strings (sample_data filenames): one allocation per
// 4 MiB instead of one per string.
class StringArena {
 public:
  absl::string_view Store(absl::string_view s);

 private:
  static constexpr size_t kBlockBytes = 4 << 20;
  std::vector<std::unique_ptr<char[]>> blocks_;
  size_t used_ = kBlockBytes;
};

// Reads the fields of one record.
class RecordReader {
 public:
  RecordReader(const std::string& path, size_t index) : path_(path), index_(index) {}

  absl::Status Error(absl::string_view field, absl::string_view what) const;
  void set_token(const Token& token) { token_ = token; }

  absl::Status ReadToken(simdjson::ondemand::value value, absl::string_view field, Token* out);
  absl::Status ReadString(simdjson::ondemand::value value, absl::string_view field,
                          std::string* out);
  absl::Status ReadStringView(simdjson::ondemand::value value, absl::string_view field,
                              StringArena* arena, absl::string_view* out);
  absl::Status ReadDouble(simdjson::ondemand::value value, absl::string_view field, double* out);
  absl::Status ReadInt64(simdjson::ondemand::value value, absl::string_view field, int64_t* out);
  absl::Status ReadInt32(simdjson::ondemand::value value, absl::string_view field, int32_t* out);
  absl::Status ReadBool(simdjson::ondemand::value value, absl::string_view field, bool* out);
  absl::Status ReadTokens(simdjson::ondemand::value value, absl::string_view field,
                          std::vector<Token>* out);
  // A JSON array of exactly `n` finite numbers.
  absl::Status ReadDoubles(simdjson::ondemand::value value, absl::string_view field, double* out,
                           size_t n);
  template <size_t N>
  absl::Status ReadArray(simdjson::ondemand::value value, absl::string_view field,
                         std::array<double, N>* out) {
    return ReadDoubles(value, field, out->data(), N);
  }

 private:
  const std::string& path_;
  size_t index_;
  Token token_;
};

// Calls `on_field(key, value, reader, record)` for every field of every record of the JSON
// array in `path`, appending records to `out`. `fields` lists the schema's fields, the first
// `num_required` of which every record must have; each may appear once. `on_field` receives the
// index into `fields`, or -1 for a field the schema does not name, which it should ignore:
// other datasets in the nuScenes schema add fields.
template <typename Record, size_t NumFields, typename OnField>
absl::Status ReadTable(const std::string& path, const std::array<const char*, NumFields>& fields,
                       size_t num_required, std::vector<Record>* out, OnField on_field);

absl::Status JsonError(const std::string& path, simdjson::error_code error,
                       absl::string_view where);

absl::Status LoadPadded(const std::string& path, simdjson::padded_string* json);

// True when nothing but whitespace follows the top-level array.
inline bool parser_at_end(simdjson::ondemand::document& doc) {
  const char* location = nullptr;
  // current_location() fails with OUT_OF_BOUNDS once the whole document is consumed.
  return doc.current_location().get(location) == simdjson::OUT_OF_BOUNDS;
}

template <size_t NumFields>
int FieldIndex(const std::array<const char*, NumFields>& fields, absl::string_view key) {
  for (size_t i = 0; i < NumFields; ++i) {
    if (key == fields[i]) return static_cast<int>(i);
  }
  return -1;
}

template <typename Record, size_t NumFields, typename OnField>
absl::Status ReadTable(const std::string& path, const std::array<const char*, NumFields>& fields,
                       size_t num_required, std::vector<Record>* out, OnField on_field) {
  static_assert(NumFields <= 32, "required fields are tracked in a 32-bit mask");
  simdjson::padded_string json;
  BEVEL_RETURN_IF_ERROR(LoadPadded(path, &json));
  simdjson::ondemand::parser parser;
  simdjson::ondemand::document doc;
  if (auto error = parser.iterate(json).get(doc)) return JsonError(path, error, "document");
  simdjson::ondemand::array records;
  if (auto error = doc.get_array().get(records)) {
    return JsonError(path, error, "the top level, which must be an array of records");
  }
  const uint32_t required = num_required == 32 ? ~0u : ((1u << num_required) - 1);
  size_t index = 0;
  for (auto element : records) {
    RecordReader reader(path, index);
    simdjson::ondemand::object object;
    if (auto error = element.get_object().get(object)) {
      return JsonError(path, error, absl::StrCat("record ", index));
    }
    Record& record = out->emplace_back();
    uint32_t seen = 0;
    for (auto field : object) {
      std::string_view raw_key;
      if (auto error = field.unescaped_key().get(raw_key)) {
        return JsonError(path, error, absl::StrCat("a key of record ", index));
      }
      const absl::string_view key(raw_key.data(), raw_key.size());
      simdjson::ondemand::value value;
      if (auto error = field.value().get(value)) {
        return JsonError(path, error, absl::StrCat("record ", index, " field '", key, "'"));
      }
      const int i = FieldIndex(fields, key);
      if (i >= 0) {
        if (seen & (1u << i)) return reader.Error(key, "appears twice");
        seen |= 1u << i;
      }
      BEVEL_RETURN_IF_ERROR(on_field(i, value, reader, record));
    }
    if ((seen & required) != required) {
      for (size_t i = 0; i < num_required; ++i) {
        if (!(seen & (1u << i))) return reader.Error(fields[i], "is missing");
      }
    }
    ++index;
  }
  if (!parser_at_end(doc)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": malformed JSON: content after the array of records"));
  }
  return absl::OkStatus();
}

}  // namespace bevel::nuscenes::internal

#endif  // BEVEL_DATASETS_NUSCENES_JSON_TABLE_H_
