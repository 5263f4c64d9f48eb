// What the libFuzzer harnesses in tests/fuzz share: a temporary directory per process, file
// writing that aborts on failure (a harness failure, never a finding), and a tiny valid nuScenes
// dataroot built with DatasetBuilder that a harness mutates one file of.
#ifndef BEVEL_TESTS_FUZZ_FUZZ_SUPPORT_H_
#define BEVEL_TESTS_FUZZ_FUZZ_SUPPORT_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/schema.h"

namespace bevel::fuzz {

// Prints "fuzz harness: <what>" and aborts: the harness could not set itself up, or a
// documented contract of the code under test does not hold (a finding).
[[noreturn]] void Die(const std::string& what);

// A fresh directory <$TMPDIR or /tmp>/bevel-<name>-XXXXXX, removed with its contents when the
// process exits normally. Every file a harness writes lies under one of these.
std::string MakeTempDir(const std::string& name);

// Writes `contents` to `path` (truncating), or dies. Not atomic: a harness owns its files.
void WriteFileOrDie(const std::string& path, absl::string_view contents);
void RemoveFileOrDie(const std::string& path);

// With BEVEL_FUZZ_VERBOSE set in the environment, prints "<what>: <status>" to stderr (to see
// what the seeds of a corpus reach); otherwise nothing.
void Report(const std::string& what, const absl::Status& status);

// The fuzzer's input as bytes.
inline absl::string_view Bytes(const uint8_t* data, size_t size) {
  return absl::string_view(reinterpret_cast<const char*>(data), size);
}

// A valid dataroot: one scene of 3 keyframes 0.5 s apart, a LIDAR_TOP sweep between keyframes
// (3 points per point file), CAM_FRONT at keyframes, a moving car (3 annotations) and a
// pedestrian (2), the standard taxonomy and the nuScenes rig.
struct TinyDataset {
  std::string dataroot;
  std::string version;
  // The JSON text of each table, in schema::kTableNames order, as written.
  std::array<std::string, nuscenes::schema::kNumTables> tables;
  std::vector<std::string> sample_tokens;
  // The point file of the LIDAR_TOP sweep before keyframe `sweep_sample`: AccumulateSweeps of
  // that sample reads it (after the keyframe's own file).
  std::string sweep_file;
  int32_t sweep_sample = 0;

  std::string TablePath(int table) const;
};

// Builds a TinyDataset into a new temporary directory named after `name`; dies on failure.
TinyDataset BuildTinyDataset(const std::string& name);

// NuScenes::Load of it with one thread; dies unless it loads.
std::unique_ptr<nuscenes::NuScenes> LoadOrDie(const TinyDataset& tiny);

}  // namespace bevel::fuzz

#endif  // BEVEL_TESTS_FUZZ_FUZZ_SUPPORT_H_
