#include "base/json.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "base/file.h"

namespace bevel {
namespace {

// RFC 6901: '~' is written ~0 and '/' is written ~1 inside a reference token.
std::string EscapePointerToken(const std::string& key) {
  std::string out;
  for (char c : key) {
    if (c == '~') {
      out += "~0";
    } else if (c == '/') {
      out += "~1";
    } else {
      out += c;
    }
  }
  return out;
}

bool FindNonFinite(const Json& value, std::string* path) {
  if (value.is_number_float()) return !std::isfinite(value.get<double>());
  if (value.is_array()) {
    for (size_t i = 0; i < value.size(); ++i) {
      if (FindNonFinite(value[i], path)) {
        path->insert(0, absl::StrCat("/", i));
        return true;
      }
    }
  } else if (value.is_object()) {
    for (const auto& [key, element] : value.items()) {
      if (FindNonFinite(element, path)) {
        path->insert(0, absl::StrCat("/", EscapePointerToken(key)));
        return true;
      }
    }
  }
  return false;
}

}  // namespace

std::string FirstNonFinite(const Json& value) {
  std::string path;
  if (!FindNonFinite(value, &path)) return "";
  return path.empty() ? "/" : path;
}

absl::StatusOr<std::string> DumpJson(const Json& value, int indent) {
  const std::string bad = FirstNonFinite(value);
  if (!bad.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("JSON value at ", bad, " is not a finite number; JSON has no NaN or inf"));
  }
  std::string text =
      value.dump(indent, ' ', /*ensure_ascii=*/false, Json::error_handler_t::replace);
  if (indent >= 0) text += '\n';
  return text;
}

absl::Status WriteJsonAtomically(const std::string& path, const Json& value, int indent) {
  absl::StatusOr<std::string> text = DumpJson(value, indent);
  if (!text.ok())
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", text.status().message()));
  return WriteFileAtomically(path, *text);
}

Json FiniteOrNull(double value) { return std::isfinite(value) ? Json(value) : Json(nullptr); }

}  // namespace bevel
