// Strict text-proto configs: an unknown field, a bad value or a malformed line is an error that
// names the file, the line and the field. Every binary loads its --config through here.
//
//   BevConfig config;
//   BEVEL_RETURN_IF_ERROR(LoadTextProto("configs/bev.textproto", &config));
#ifndef BEVEL_BASE_TEXTPROTO_H_
#define BEVEL_BASE_TEXTPROTO_H_

#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "google/protobuf/message.h"

namespace bevel {

// Parses `text` into `message` (merged over its current contents, so defaults set in code
// stay unless the text overrides them). `source_name` names the text in errors.
absl::Status ParseTextProto(absl::string_view text, absl::string_view source_name,
                            google::protobuf::Message* message);

// Sets every unset singular scalar field (numbers, bools, strings, enums) of `message` to its
// declared default, so that printing it shows every value. Nested messages are left alone.
void FillScalarDefaults(google::protobuf::Message* message);

// Sets every field that `overlay` sets onto `base`: nested messages field by field, repeated
// fields replaced whole (not appended, as MergeFrom would), scalars overwritten. What a config
// overlay means: "this config is that one, except for ...".
void Overlay(const google::protobuf::Message& overlay, google::protobuf::Message* base);

// Reads and parses the file at `path`. Missing file: kNotFound; parse error: kInvalidArgument
// with "path:line:column: message".
absl::Status LoadTextProto(const std::string& path, google::protobuf::Message* message);

// An error naming the first float or double field (nested and repeated ones included) that is
// NaN or infinite: the text format reads "inf" and "nan", which no config value may be.
absl::Status CheckFinite(const google::protobuf::Message& message, absl::string_view source_name);

// An error naming the first repeated field (nested ones included) with more than `max_entries`
// entries, and `limit`, the config field that sets the bound: a config is read by people, and
// a million entries is a mistake that would otherwise cost memory and time before it fails.
absl::Status CheckRepeatedSizes(const google::protobuf::Message& message, int64_t max_entries,
                                absl::string_view source_name, absl::string_view limit);

// The text form of `message` with a header that names its schema, as checked-in configs have.
std::string ToTextProto(const google::protobuf::Message& message);

// Writes ToTextProto(message) to `path` atomically.
absl::Status WriteTextProto(const std::string& path, const google::protobuf::Message& message);

}  // namespace bevel

#endif  // BEVEL_BASE_TEXTPROTO_H_
