// NuScenes::Load on a tiny valid dataroot with its tables replaced by the input. The first
// byte says how:
//   bit 0     0: the rest of the input is ONE table, chosen by bits 3-7 (modulo 13, in
//                schema::kTableNames order); the other twelve stay valid.
//             1: the rest is the WHOLE set of tables, as sections "#file <table>.json\n<JSON>"
//                (each "#file " at the start of a line); a table without a section is absent.
//   bit 1     two loader threads instead of one.
//   bit 2     64-byte chunks instead of 4 MiB, so that tables are split and parsed in pieces.
// Load must return OK or an error Status. When it returns OK, the public accessors are walked:
// a dataset that loaded must be safe to use.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/schema.h"
#include "tests/fuzz/fuzz_support.h"

namespace bevel::fuzz {
namespace {

using nuscenes::kNone;
using nuscenes::NuScenes;
using nuscenes::schema::kNumTables;
using nuscenes::schema::kTableNames;

constexpr absl::string_view kMarker = "#file ";

// The (name, content) sections of a whole-dataroot input: each starts with kMarker at the start
// of a line and runs to the next one; text before the first is ignored.
std::vector<std::pair<absl::string_view, absl::string_view>> Sections(absl::string_view body) {
  constexpr absl::string_view kNext = "\n#file ";
  std::vector<std::pair<absl::string_view, absl::string_view>> sections;
  size_t at = absl::StartsWith(body, kMarker) ? 0 : body.find(kNext);
  if (at != 0 && at != absl::string_view::npos) ++at;  // past the '\n'
  while (at != absl::string_view::npos) {
    const size_t newline = body.find(kNext, at);  // body[at] is '#': always progresses
    const size_t end = newline == absl::string_view::npos ? body.size() : newline + 1;
    absl::string_view section = body.substr(at, end - at);
    section.remove_prefix(kMarker.size());
    const size_t name_end = section.find('\n');
    if (name_end == absl::string_view::npos) {
      sections.emplace_back(section, absl::string_view());
    } else {
      sections.emplace_back(section.substr(0, name_end), section.substr(name_end + 1));
    }
    at = newline == absl::string_view::npos ? newline : newline + 1;
  }
  return sections;
}

void Check(bool ok, const std::string& what) {
  if (!ok) Die(absl::StrCat("a dataset that loaded breaks a contract: ", what));
}

// Every accessor of a loaded dataset, on every record.
void Walk(const NuScenes& n) {
  for (size_t s = 0; s < n.scenes().size(); ++s) {
    for (int32_t sample : n.SceneSamples(static_cast<int32_t>(s))) {
      Check(sample >= 0 && sample < static_cast<int32_t>(n.samples().size()), "SceneSamples");
    }
    Check(n.FindScene(n.scenes()[s].token) != kNone, "FindScene of a scene's token");
    n.FindSceneByName(n.scenes()[s].name);
  }
  for (size_t i = 0; i < n.instances().size(); ++i) {
    for (int32_t a : n.InstanceAnnotations(static_cast<int32_t>(i))) {
      Check(a >= 0 && a < static_cast<int32_t>(n.sample_annotations().size()),
            "InstanceAnnotations");
    }
    Check(n.FindInstance(n.instances()[i].token) != kNone, "FindInstance");
  }
  for (size_t s = 0; s < n.samples().size(); ++s) {
    const int32_t sample = static_cast<int32_t>(s);
    const int32_t found = n.FindSample(n.samples()[s].token);
    Check(found != kNone && n.samples()[found].token == n.samples()[s].token, "FindSample");
    n.SampleDataOf(sample, "LIDAR_TOP");
    n.SampleDataOf(sample, "CAM_FRONT");
    for (int32_t a : n.SampleAnnotations(sample)) {
      Check(a >= 0 && a < static_cast<int32_t>(n.sample_annotations().size()), "SampleAnnotations");
      const nuscenes::SampleAnnotation& ann = n.sample_annotations()[a];
      Check(ann.sample == sample, "SampleAnnotations lists another sample's annotation");
      n.CategoryNameOf(ann);
      nuscenes::BoxVelocity(n, a);
      nuscenes::VisibleInCamera(n, a, "CAM_FRONT");
      nuscenes::GlobalBox(ann);
    }
  }
  for (const nuscenes::SampleData& sd : n.sample_data()) {
    n.SensorOf(sd);
    n.PathOf(sd);
    Check(n.FindSampleData(sd.token) != kNone, "FindSampleData");
  }
  for (const nuscenes::SampleAnnotation& ann : n.sample_annotations()) {
    Check(n.FindSampleAnnotation(ann.token) != kNone, "FindSampleAnnotation");
  }
}

}  // namespace
}  // namespace bevel::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace bevel::fuzz;
  static const TinyDataset& tiny = *new TinyDataset(BuildTinyDataset("table-fuzzer"));
  if (size == 0) return 0;
  const uint8_t control = data[0];
  const absl::string_view body = Bytes(data + 1, size - 1);

  // The tables this input changes (written, or removed when absent).
  bool changed[kNumTables] = {};
  if ((control & 1) == 0) {
    const int table = (control >> 3) % kNumTables;
    WriteFileOrDie(tiny.TablePath(table), body);
    changed[table] = true;
  } else {
    bool present[kNumTables] = {};
    for (const auto& [name, content] : Sections(body)) {
      for (int t = 0; t < kNumTables; ++t) {
        if (name == absl::StrCat(kTableNames[t], ".json")) {
          WriteFileOrDie(tiny.TablePath(t), content);
          present[t] = true;
        }
      }
    }
    for (int t = 0; t < kNumTables; ++t) {
      if (!present[t]) RemoveFileOrDie(tiny.TablePath(t));
      changed[t] = true;
    }
  }

  bevel::nuscenes::LoadOptions options;
  options.num_threads = (control & 2) ? 2 : 1;
  if (control & 4) options.chunk_bytes = 64;
  auto nusc = NuScenes::Load(tiny.dataroot, tiny.version, options);
  Report("NuScenes::Load", nusc.status());
  if (nusc.ok()) Walk(**nusc);

  for (int t = 0; t < kNumTables; ++t) {
    if (changed[t]) WriteFileOrDie(tiny.TablePath(t), tiny.tables[t]);
  }
  return 0;
}
