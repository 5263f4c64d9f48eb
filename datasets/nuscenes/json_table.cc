#include "datasets/nuscenes/json_table.h"

#include <algorithm>
#include <cstdlib>

#include "tools/base/file.h"

namespace bevel::nuscenes::internal {

absl::string_view StringArena::Store(absl::string_view s) {
  // No JSON string is near 2^40 bytes; saying so keeps GCC's -Wstringop-overflow quiet.
  if (s.size() > (size_t{1} << 40)) std::abort();
  if (s.size() > kBlockBytes) {
    // Its own block, placed before the current one so that back() keeps filling.
    auto own = std::make_unique<char[]>(s.size());
    std::copy(s.begin(), s.end(), own.get());
    absl::string_view stored(own.get(), s.size());
    blocks_.insert(blocks_.empty() ? blocks_.end() : blocks_.end() - 1, std::move(own));
    return stored;
  }
  if (used_ + s.size() > kBlockBytes) {
    blocks_.push_back(std::make_unique<char[]>(kBlockBytes));
    used_ = 0;
  }
  char* dst = blocks_.back().get() + used_;
  std::copy(s.begin(), s.end(), dst);
  used_ += s.size();
  return absl::string_view(dst, s.size());
}

absl::Status JsonError(const std::string& path, simdjson::error_code error,
                       absl::string_view where) {
  return absl::InvalidArgumentError(
      absl::StrCat(path, ": malformed JSON at ", where, ": ", simdjson::error_message(error)));
}

absl::Status LoadPadded(const std::string& path, simdjson::padded_string* json) {
  absl::StatusOr<std::string> bytes = ReadFileToString(path);
  if (!bytes.ok()) return bytes.status();
  *json = simdjson::padded_string(*bytes);
  return absl::OkStatus();
}

absl::Status RecordReader::Error(absl::string_view field, absl::string_view what) const {
  std::string record = absl::StrCat("record ", index_);
  if (!token_.is_null()) absl::StrAppend(&record, " (token ", token_.ToString(), ")");
  return absl::InvalidArgumentError(
      absl::StrCat(path_, ": ", record, ": field '", field, "' ", what));
}

absl::Status RecordReader::ReadToken(simdjson::ondemand::value value, absl::string_view field,
                                     Token* out) {
  std::string_view text;
  if (auto error = value.get_string().get(text)) {
    return Error(field, absl::StrCat("is not a string (", simdjson::error_message(error), ")"));
  }
  absl::StatusOr<Token> token = Token::Parse(absl::string_view(text.data(), text.size()));
  if (!token.ok()) return Error(field, token.status().message());
  *out = *token;
  return absl::OkStatus();
}

absl::Status RecordReader::ReadString(simdjson::ondemand::value value, absl::string_view field,
                                      std::string* out) {
  std::string_view text;
  if (value.is_null()) {
    out->clear();
    return absl::OkStatus();
  }
  if (auto error = value.get_string().get(text)) {
    return Error(field, absl::StrCat("is not a string (", simdjson::error_message(error), ")"));
  }
  out->assign(text);
  return absl::OkStatus();
}

absl::Status RecordReader::ReadStringView(simdjson::ondemand::value value, absl::string_view field,
                                          StringArena* arena, absl::string_view* out) {
  std::string_view text;
  if (auto error = value.get_string().get(text)) {
    return Error(field, absl::StrCat("is not a string (", simdjson::error_message(error), ")"));
  }
  *out = arena->Store(absl::string_view(text.data(), text.size()));
  return absl::OkStatus();
}

absl::Status RecordReader::ReadDouble(simdjson::ondemand::value value, absl::string_view field,
                                      double* out) {
  if (auto error = value.get_double().get(*out)) {
    return Error(field, absl::StrCat("is not a number (", simdjson::error_message(error), ")"));
  }
  if (!std::isfinite(*out)) return Error(field, "is not finite");
  return absl::OkStatus();
}

absl::Status RecordReader::ReadInt64(simdjson::ondemand::value value, absl::string_view field,
                                     int64_t* out) {
  if (auto error = value.get_int64().get(*out)) {
    return Error(field, absl::StrCat("is not an integer (", simdjson::error_message(error), ")"));
  }
  return absl::OkStatus();
}

absl::Status RecordReader::ReadInt32(simdjson::ondemand::value value, absl::string_view field,
                                     int32_t* out) {
  int64_t wide = 0;
  BEVEL_RETURN_IF_ERROR(ReadInt64(value, field, &wide));
  if (wide < INT32_MIN || wide > INT32_MAX) return Error(field, "is out of range");
  *out = static_cast<int32_t>(wide);
  return absl::OkStatus();
}

absl::Status RecordReader::ReadBool(simdjson::ondemand::value value, absl::string_view field,
                                    bool* out) {
  if (auto error = value.get_bool().get(*out)) {
    return Error(field,
                 absl::StrCat("is not true or false (", simdjson::error_message(error), ")"));
  }
  return absl::OkStatus();
}

absl::Status RecordReader::ReadTokens(simdjson::ondemand::value value, absl::string_view field,
                                      std::vector<Token>* out) {
  simdjson::ondemand::array array;
  if (auto error = value.get_array().get(array)) {
    return Error(field, absl::StrCat("is not an array (", simdjson::error_message(error), ")"));
  }
  out->clear();
  for (auto element : array) {
    simdjson::ondemand::value item;
    if (auto error = element.get(item)) {
      return Error(field, simdjson::error_message(error));
    }
    Token token;
    BEVEL_RETURN_IF_ERROR(ReadToken(item, field, &token));
    out->push_back(token);
  }
  return absl::OkStatus();
}

absl::Status RecordReader::ReadDoubles(simdjson::ondemand::value value, absl::string_view field,
                                       double* out, size_t n) {
  simdjson::ondemand::array array;
  if (auto error = value.get_array().get(array)) {
    return Error(field, absl::StrCat("is not an array of ", n, " numbers (",
                                     simdjson::error_message(error), ")"));
  }
  size_t count = 0;
  for (auto element : array) {
    double v = 0;
    if (auto error = element.get_double().get(v)) {
      return Error(field, absl::StrCat("element ", count, " is not a number (",
                                       simdjson::error_message(error), ")"));
    }
    if (!std::isfinite(v)) return Error(field, absl::StrCat("element ", count, " is not finite"));
    if (count < n) out[count] = v;
    ++count;
  }
  if (count != n) return Error(field, absl::StrCat("has ", count, " elements, not ", n));
  return absl::OkStatus();
}

}  // namespace bevel::nuscenes::internal
