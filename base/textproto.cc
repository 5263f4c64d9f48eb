#include "base/textproto.h"

#include <cmath>
#include <functional>
#include <memory>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "google/protobuf/io/tokenizer.h"
#include "google/protobuf/text_format.h"

namespace bevel {
namespace {

// Collects protobuf's parse errors, which carry the line, column and field name.
class ErrorCollector : public google::protobuf::io::ErrorCollector {
 public:
  ErrorCollector(absl::string_view source, absl::string_view text)
      : source_(source), lines_(absl::StrSplit(text, '\n')) {}
  void AddError(int line, int column, const std::string& message) override {
    // protobuf counts from 0; editors count from 1.
    std::string error = absl::StrCat(source_, ":", line + 1, ":", column + 1, ": ", message);
    // protobuf names the field for unknown fields but not for bad values: name it from the
    // line, whose first word is the field.
    if (line >= 0 && line < static_cast<int>(lines_.size())) {
      absl::string_view rest = absl::StripLeadingAsciiWhitespace(lines_[line]);
      size_t end = 0;
      while (end < rest.size() && (absl::ascii_isalnum(rest[end]) || rest[end] == '_')) ++end;
      if (end > 0 && !absl::StrContains(message, rest.substr(0, end))) {
        absl::StrAppend(&error, " (field '", rest.substr(0, end), "')");
      }
    }
    errors_.push_back(std::move(error));
  }
  void AddWarning(int line, int column, const std::string& message) override {
    AddError(line, column, message);
  }
  const std::vector<std::string>& errors() const { return errors_; }

 private:
  std::string source_;
  std::vector<absl::string_view> lines_;
  std::vector<std::string> errors_;
};

}  // namespace

void Overlay(const google::protobuf::Message& overlay, google::protobuf::Message* base) {
  using google::protobuf::FieldDescriptor;
  const auto* r = overlay.GetReflection();
  std::vector<const FieldDescriptor*> fields;
  r->ListFields(overlay, &fields);
  for (const FieldDescriptor* f : fields) {
    if (f->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE && !f->is_repeated()) {
      Overlay(r->GetMessage(overlay, f), base->GetReflection()->MutableMessage(base, f));
      continue;
    }
    // The field alone, merged over a cleared field: repeated ones are replaced.
    base->GetReflection()->ClearField(base, f);
    std::unique_ptr<google::protobuf::Message> only(overlay.New());
    only->CopyFrom(overlay);
    for (const FieldDescriptor* g : fields) {
      if (g != f) only->GetReflection()->ClearField(only.get(), g);
    }
    base->MergeFrom(*only);
  }
}

void FillScalarDefaults(google::protobuf::Message* m) {
  const auto* d = m->GetDescriptor();
  const auto* r = m->GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const auto* f = d->field(i);
    if (f->is_repeated() || r->HasField(*m, f)) continue;
    switch (f->cpp_type()) {
      case google::protobuf::FieldDescriptor::CPPTYPE_INT32:
        r->SetInt32(m, f, r->GetInt32(*m, f));
        break;
      case google::protobuf::FieldDescriptor::CPPTYPE_INT64:
        r->SetInt64(m, f, r->GetInt64(*m, f));
        break;
      case google::protobuf::FieldDescriptor::CPPTYPE_UINT32:
        r->SetUInt32(m, f, r->GetUInt32(*m, f));
        break;
      case google::protobuf::FieldDescriptor::CPPTYPE_UINT64:
        r->SetUInt64(m, f, r->GetUInt64(*m, f));
        break;
      case google::protobuf::FieldDescriptor::CPPTYPE_DOUBLE:
        r->SetDouble(m, f, r->GetDouble(*m, f));
        break;
      case google::protobuf::FieldDescriptor::CPPTYPE_FLOAT:
        r->SetFloat(m, f, r->GetFloat(*m, f));
        break;
      case google::protobuf::FieldDescriptor::CPPTYPE_BOOL:
        r->SetBool(m, f, r->GetBool(*m, f));
        break;
      case google::protobuf::FieldDescriptor::CPPTYPE_ENUM:
        r->SetEnum(m, f, r->GetEnum(*m, f));
        break;
      case google::protobuf::FieldDescriptor::CPPTYPE_STRING:
        r->SetString(m, f, r->GetString(*m, f));
        break;
      default:  // messages
        break;
    }
  }
}

absl::Status ParseTextProto(absl::string_view text, absl::string_view source_name,
                            google::protobuf::Message* message) {
  ErrorCollector collector(source_name, text);
  google::protobuf::TextFormat::Parser parser;
  parser.RecordErrorsTo(&collector);
  parser.AllowUnknownField(false);
  parser.AllowUnknownExtension(false);
  if (!parser.MergeFromString(std::string(text), message) || !collector.errors().empty()) {
    if (collector.errors().empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(source_name, ": not a valid ", message->GetTypeName()));
    }
    return absl::InvalidArgumentError(absl::StrCat(absl::StrJoin(collector.errors(), "; "),
                                                   " (parsing ", message->GetTypeName(), ")"));
  }
  return absl::OkStatus();
}

namespace {

// The path (a.b[2].c) of the first field of `m`, or of a message in it, for which
// `finding(m, f)` describes something wrong (non-empty); the path ends with that description.
// The one walk of CheckFinite and CheckRepeatedSizes.
bool FindField(const google::protobuf::Message& m,
               const std::function<std::string(const google::protobuf::Message&,
                                               const google::protobuf::FieldDescriptor*)>& finding,
               std::string* path) {
  using google::protobuf::FieldDescriptor;
  const google::protobuf::Reflection* r = m.GetReflection();
  std::vector<const FieldDescriptor*> fields;
  r->ListFields(m, &fields);
  for (const FieldDescriptor* f : fields) {
    const std::string found = finding(m, f);
    if (!found.empty()) {
      *path = absl::StrCat(f->name(), found);
      return true;
    }
    if (f->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE) continue;
    const int n = f->is_repeated() ? r->FieldSize(m, f) : 1;
    for (int i = 0; i < n; ++i) {
      const google::protobuf::Message& sub =
          f->is_repeated() ? r->GetRepeatedMessage(m, f, i) : r->GetMessage(m, f);
      std::string inner;
      if (FindField(sub, finding, &inner)) {
        *path = f->is_repeated() ? absl::StrCat(f->name(), "[", i, "].", inner)
                                 : absl::StrCat(f->name(), ".", inner);
        return true;
      }
    }
  }
  return false;
}

// " = v" (or "[i] = v") for the first value of float or double field `f` of `m` that is NaN or
// infinite, else "".
std::string NonFiniteValue(const google::protobuf::Message& m,
                           const google::protobuf::FieldDescriptor* f) {
  using google::protobuf::FieldDescriptor;
  const google::protobuf::Reflection* r = m.GetReflection();
  if (f->cpp_type() != FieldDescriptor::CPPTYPE_DOUBLE &&
      f->cpp_type() != FieldDescriptor::CPPTYPE_FLOAT) {
    return "";
  }
  const bool is_double = f->cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE;
  const int n = f->is_repeated() ? r->FieldSize(m, f) : 1;
  for (int i = 0; i < n; ++i) {
    const double v = f->is_repeated() ? (is_double ? r->GetRepeatedDouble(m, f, i)
                                                   : r->GetRepeatedFloat(m, f, i))
                                      : (is_double ? r->GetDouble(m, f) : r->GetFloat(m, f));
    if (!std::isfinite(v)) {
      return f->is_repeated() ? absl::StrCat("[", i, "] = ", v) : absl::StrCat(" = ", v);
    }
  }
  return "";
}

}  // namespace

absl::Status CheckFinite(const google::protobuf::Message& message, absl::string_view source_name) {
  std::string path;
  if (!FindField(message, NonFiniteValue, &path)) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat(source_name, ": ", message.GetTypeName(), ".",
                                                 path, ": every number must be finite"));
}

absl::Status CheckRepeatedSizes(const google::protobuf::Message& message, int64_t max_entries,
                                absl::string_view source_name, absl::string_view limit) {
  const auto oversized = [max_entries](const google::protobuf::Message& m,
                                       const google::protobuf::FieldDescriptor* f) {
    const int n = f->is_repeated() ? m.GetReflection()->FieldSize(m, f) : 1;
    return n > max_entries ? absl::StrCat(": ", n, " entries") : std::string();
  };
  std::string path;
  if (!FindField(message, oversized, &path)) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat(source_name, ": ", message.GetTypeName(), ".",
                                                 path, ", more than ", limit, " (", max_entries,
                                                 ") allows"));
}

absl::Status LoadTextProto(const std::string& path, google::protobuf::Message* message) {
  BEVEL_ASSIGN_OR_RETURN(std::string text, ReadFileToString(path));
  return ParseTextProto(text, path, message);
}

std::string ToTextProto(const google::protobuf::Message& message) {
  std::string body;
  google::protobuf::TextFormat::PrintToString(message, &body);
  return absl::StrCat("# proto-file: ", message.GetDescriptor()->file()->name(),
                      "\n# proto-message: ", message.GetDescriptor()->full_name(), "\n\n", body);
}

absl::Status WriteTextProto(const std::string& path, const google::protobuf::Message& message) {
  return WriteFileAtomically(path, ToTextProto(message));
}

}  // namespace bevel
