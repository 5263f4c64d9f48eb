// nuScenes detection and tracking results files. The input is written as a results file and:
//   - ReadResults of it: OK or an error Status;
//   - ValidateResults of what it read: without a dataset, against the tiny dataset, and against
//     an expected-sample list;
//   - the round trip results.h promises: ResultsToJson of what ReadResults returned succeeds
//     (a NaN velocity, the devkit's "no velocity", is written as a bare NaN), and ReadResults
//     of that text gives the same results back, NaN where there was NaN.
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "base/json.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "tests/fuzz/fuzz_support.h"

namespace bevel::fuzz {
namespace {

using nuscenes::ResultBox;
using nuscenes::Results;

void Check(bool ok, const std::string& what) {
  if (!ok) Die(absl::StrCat("results round trip: ", what));
}

// Equal, or both NaN (a velocity component).
bool SameVelocity(const std::array<double, 2>& a, const std::array<double, 2>& b) {
  for (size_t k = 0; k < 2; ++k) {
    if (!(a[k] == b[k] || (std::isnan(a[k]) && std::isnan(b[k])))) return false;
  }
  return true;
}

bool SameBox(const ResultBox& a, const ResultBox& b) {
  return a.sample_token == b.sample_token && a.translation == b.translation &&
         a.size_wlh == b.size_wlh && a.rotation == b.rotation &&
         SameVelocity(a.velocity, b.velocity) && a.name == b.name && a.score == b.score &&
         a.attribute_name == b.attribute_name && a.tracking_id == b.tracking_id;
}

void CheckSame(const Results& a, const Results& b) {
  Check(a.tracking == b.tracking, "tracking differs");
  // The same JSON value: the text may differ in how a number is spelled.
  Check(Json::parse(a.meta_json, nullptr, false) == Json::parse(b.meta_json, nullptr, false),
        absl::StrCat("meta differs: ", a.meta_json, " vs ", b.meta_json));
  Check(a.samples == b.samples, "sample order differs");
  Check(a.boxes.size() == b.boxes.size(), "sample count differs");
  for (const auto& [sample, boxes] : a.boxes) {
    auto it = b.boxes.find(sample);
    Check(it != b.boxes.end(), absl::StrCat("sample ", sample, " is lost"));
    Check(it->second.size() == boxes.size(), absl::StrCat("sample ", sample, ": box count"));
    for (size_t i = 0; i < boxes.size(); ++i) {
      Check(SameBox(boxes[i], it->second[i]), absl::StrCat("sample ", sample, " box ", i));
    }
  }
}

struct State {
  TinyDataset tiny = BuildTinyDataset("results-fuzzer");
  std::unique_ptr<nuscenes::NuScenes> nusc = LoadOrDie(tiny);
  std::string dir = MakeTempDir("results-fuzzer-files");
  std::string input = dir + "/results.json";
  std::string again = dir + "/again.json";
};

}  // namespace
}  // namespace bevel::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace bevel::fuzz;
  static State& state = *new State();
  WriteFileOrDie(state.input, Bytes(data, size));
  std::vector<std::string> warnings;
  absl::StatusOr<Results> results = bevel::nuscenes::ReadResults(state.input, &warnings);
  Report("ReadResults", results.status());
  if (!results.ok()) return 0;

  bevel::nuscenes::ValidateResults(*results, nullptr);
  const std::vector<std::string> problems =
      bevel::nuscenes::ValidateResults(*results, state.nusc.get(), nullptr, &warnings);
  Report(absl::StrCat("ValidateResults: ", problems.size(), " problem(s), ", warnings.size(),
                      " warning(s)"),
         absl::OkStatus());
  const std::vector<std::string> expected = {state.tiny.sample_tokens[0], "not-a-token"};
  bevel::nuscenes::ValidateResults(*results, state.nusc.get(), &expected);
  bevel::nuscenes::ValidateResults(*results, nullptr, &expected, &warnings);

  absl::StatusOr<std::string> text = bevel::nuscenes::ResultsToJson(*results);
  Check(text.ok(),
        absl::StrCat("ResultsToJson of what ReadResults read: ", text.status().ToString()));
  WriteFileOrDie(state.again, *text);
  absl::StatusOr<Results> again = bevel::nuscenes::ReadResults(state.again);
  Check(again.ok(),
        absl::StrCat("ReadResults of ResultsToJson's text: ", again.status().ToString()));
  CheckSame(*results, *again);
  return 0;
}
