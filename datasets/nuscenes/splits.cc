#include "datasets/nuscenes/splits.h"

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace bevel::nuscenes {

// Generated from splits/*.txt by the genrule in BUILD.
extern const char kSplitTrain[];
extern const char kSplitVal[];
extern const char kSplitTest[];
extern const char kSplitMiniTrain[];
extern const char kSplitMiniVal[];

namespace {

std::vector<std::string> Lines(const char* text) {
  std::vector<std::string> out;
  for (absl::string_view line : absl::StrSplit(text, '\n', absl::SkipWhitespace())) {
    out.emplace_back(absl::StripAsciiWhitespace(line));
  }
  return out;
}

}  // namespace

absl::StatusOr<std::vector<std::string>> OfficialSplit(absl::string_view name) {
  if (name == "train") return Lines(kSplitTrain);
  if (name == "val") return Lines(kSplitVal);
  if (name == "test") return Lines(kSplitTest);
  if (name == "mini_train") return Lines(kSplitMiniTrain);
  if (name == "mini_val") return Lines(kSplitMiniVal);
  return absl::InvalidArgumentError(
      absl::StrCat("unknown official split '", name, "' (train, val, test, mini_train, mini_val)"));
}

std::string OfficialSplitOf(absl::string_view scene_name) {
  static const auto* const kIndex = [] {
    auto* index = new absl::flat_hash_map<std::string, std::string>();
    for (const char* split : {"train", "val", "test"}) {
      // Keep the StatusOr alive: a range-for over `*OfficialSplit(...)` would dangle.
      std::vector<std::string> scenes = *OfficialSplit(split);
      for (std::string& scene : scenes) index->emplace(std::move(scene), split);
    }
    return index;
  }();
  auto it = kIndex->find(scene_name);
  return it == kIndex->end() ? "" : it->second;
}

}  // namespace bevel::nuscenes
