// The one way bevel writes JSON: build a Json value (nlohmann's, keys kept in insertion order)
// and print it with DumpJson, which refuses a non-finite number instead of letting nlohmann
// print it as null. Reading stays with simdjson (datasets/nuscenes).
//
//   Json report = {{"name", "fd"}, {"mean_mps", 0.42}};
//   BEVEL_ASSIGN_OR_RETURN(std::string text, DumpJson(report, 2));
#ifndef BEVEL_BASE_JSON_H_
#define BEVEL_BASE_JSON_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "nlohmann/json.hpp"

namespace bevel {

using Json = nlohmann::ordered_json;

// The JSON pointer (RFC 6901, e.g. /methods/3/mean_mps) of the first non-finite number in
// `value`, or an empty string when every number is finite.
std::string FirstNonFinite(const Json& value);

// `value` as JSON text: compact when indent < 0, else pretty-printed with `indent` spaces.
// Invalid UTF-8 in a string is replaced (U+FFFD), control characters are escaped. A NaN or an
// infinity anywhere is an error naming its JSON pointer.
absl::StatusOr<std::string> DumpJson(const Json& value, int indent = 2);

// DumpJson, then WriteFileAtomically; errors name `path`.
absl::Status WriteJsonAtomically(const std::string& path, const Json& value, int indent = 2);

// A finite number as itself, anything else as null: for statistics that are legitimately
// undefined (an empty bin's mean), written on purpose rather than by accident.
Json FiniteOrNull(double value);

}  // namespace bevel

#endif  // BEVEL_BASE_JSON_H_
