// What the catalogue tests share: a case (one bad input or fault, the error it must give and
// what it must leave), the runner that checks each in a directory of its own, and the inputs
// the cases start from.
#ifndef BEVEL_TESTS_CATALOGUE_CATALOGUE_H_
#define BEVEL_TESTS_CATALOGUE_CATALOGUE_H_

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "estimation/evaluation.h"
#include "learning/learning.pb.h"

namespace bevel::catalogue {

// $TEST_TMPDIR.
std::string Tmp();

// Every regular file under `root` with its bytes (empty when `root` does not exist), but for
// lock files (<dir>.lock), which hold their last holder's pid and are not outputs.
std::map<std::string, std::string> Snapshot(const std::string& root);

struct Case {
  std::string category;
  std::string name;
  // The step under test, run in the case's directory `dir`.
  std::function<absl::Status(const std::string& dir)> run;
  absl::StatusCode code;           // kOk: a documented warning, or an accepted input
  std::vector<std::string> named;  // what the message must name (file, record, field)
  // Makes the bad input in `dir` before the step; the step must then leave `dir` exactly as
  // this made it. Without it the step's own checks say what must be left.
  std::function<void(const std::string& dir)> prepare = nullptr;
};

// Runs each case in <TEST_TMPDIR>/<prefix><i>: its status code, the names its message must
// hold, its directory unchanged (cases with `prepare`), and no staging folder or temporary
// left. Prints and returns the number of cases per category.
std::map<std::string, int> RunCases(const std::vector<Case>& cases, const std::string& prefix);

// A copy of a small valid dataroot (datasets/nuscenes/test:small_dataset) into `dir`.
std::string SmallDataroot(const std::string& dir);

// `n` windows of a made-up evaluation (fd off by 1 + (i % 10)/10 m/s, kalman_rts by 0.25 m/s),
// for the steps that write reports.
std::vector<estimation::WindowResult> MadeUpResults(int n);

// The meta of the test checkpoints: the default model, 4 frames, 22 BEV channels (mean 0, std 1).
inline constexpr int kTestCheckpointFrames = 4, kTestCheckpointChannels = 22;
learning::CheckpointMeta TestCheckpointMeta();

// Saves a checkpoint of TestCheckpointMeta's model (with `epochs_done`) that LoadCheckpoint reads
// back.
absl::Status SaveTestCheckpoint(const std::string& path, int epochs_done = 0);

// Writes <dir>/c.textproto: a config a run can start from (data under <dir>/data, which
// StartRun never reads), then `extra`; its path.
std::string WriteRunConfig(const std::string& dir, const std::string& extra = "");

// The synthetic "tiny" preset (seed 7), generated once per test process; its dataroot.
const std::string& TinySynthetic();

}  // namespace bevel::catalogue

#endif  // BEVEL_TESTS_CATALOGUE_CATALOGUE_H_
