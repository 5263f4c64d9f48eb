// The scan of a results file's text, for ReadResults (results.h). simdjson's DOM parser refuses
// a whole document for one bad number and says neither where nor which; it also refuses what
// the devkit's Python json module reads: bare NaN (the devkit's "no velocity") and integers
// beyond 64 bits. So when the text has "NaN" in it, or simdjson refuses it, Scan walks the JSON
// grammar once, keeping the path of keys and indices down to the current token:
//  - the first problem becomes an error naming that path (results["S"][3].velocity[1]) and the
//    line and column: a number out of range of a double, Infinity, a NaN outside a velocity, a
//    stray character, a bad string;
//  - otherwise it gives a copy of the text in which every NaN velocity component is `null`
//    (noting where: ReadResults maps exactly those nulls back to NaN; a null the file itself
//    has stays an error) and every integer beyond 64 bits has ".0" appended (a double then, as
//    Python's float() of it), for simdjson to parse.
#ifndef BEVEL_DATASETS_NUSCENES_JSON_SCANNER_H_
#define BEVEL_DATASETS_NUSCENES_JSON_SCANNER_H_

#include <cstddef>
#include <string>
#include <tuple>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace bevel::nuscenes::json_scanner {

// A NaN velocity component: its sample's ordinal in "results", the box index, the component.
using NanSite = std::tuple<size_t, size_t, size_t>;

struct Scanned {
  std::string patched;             // the text, NaN velocities null, huge integers doubles
  std::vector<NanSite> nan_sites;  // in file order, so sorted
};

// The first problem, as "where: what (line L, column C)"; or the patched text.
absl::StatusOr<Scanned> Scan(absl::string_view text);

// A text for messages: at most `max` characters of `s`.
std::string Clip(absl::string_view s, size_t max = 40);

}  // namespace bevel::nuscenes::json_scanner

#endif  // BEVEL_DATASETS_NUSCENES_JSON_SCANNER_H_
