// Tunes the classical rivals on the validation split (experiments/baseline_tuning.h) and writes
// the search: tuning.md, tuning.json and tuned.textproto (the fields that freeze the winners,
// to copy into the benchmark's config). The test split is never read.
//   bazel run //experiments:tune_baselines [-- --config=FILE --out=runs/tune_baselines]
#include <chrono>
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "experiments/baseline_tuning.h"
#include "experiments/pipeline.h"

ABSL_FLAG(std::string, config, "",
          "ExperimentConfig text proto (default: experiments/configs/bench.textproto).");
ABSL_FLAG(std::string, out, "runs/tune_baselines", "Run directory.");

namespace {

namespace ex = bevel::experiments;

bevel::Json RowsJson(const std::vector<ex::TuningRow>& rows) {
  bevel::Json out = bevel::Json::array();
  for (const ex::TuningRow& r : rows) {
    out.push_back({{"sigma_a_mps2", r.sigma_a_mps2},
                   {"flow_std_mps", r.flow_std_mps},
                   {"gate_sigma", r.gate_sigma},
                   {"mean_mps", r.mean_mps},
                   {"median_mps", r.median_mps},
                   {"heading_mean_mps", r.heading_mean_mps}});
  }
  return out;
}

absl::Status Run() {
  const auto start = std::chrono::steady_clock::now();
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_ASSIGN_OR_RETURN(
      ex::OpenedRun run,
      ex::OpenRun(absl::GetFlag(FLAGS_config), "experiments/configs/bench.textproto", out));
  auto& [config, nusc, index, staged] = run;
  const std::string split = config.eval_split();
  std::fprintf(stderr, "tuning the classical rivals on %s (never %s)\n", split.c_str(),
               config.test_split().empty() ? "a test split" : config.test_split().c_str());
  BEVEL_ASSIGN_OR_RETURN(auto windows, ex::ResolveSplit(*nusc, index, config, split));
  BEVEL_ASSIGN_OR_RETURN(
      const ex::BaselineTuning tuning,
      ex::TuneBaselines(
          *nusc, windows, config, ex::TuningGrid(), split, [&](const std::string& line) {
            const double s =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
            std::fprintf(stderr, "[tune %6.0fs] %s\n", s, line.c_str());
          }));
  const std::string& dir = staged.path();
  const std::string command =
      absl::StrCat("bazel run //experiments:tune_baselines -- --config=",
                   absl::GetFlag(FLAGS_config).empty() ? "experiments/configs/bench.textproto"
                                                       : absl::GetFlag(FLAGS_config));
  BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(
      absl::StrCat(dir, "/tuning.md"),
      absl::StrCat(ex::TuningMarkdown(tuning), "\nMade by `", command, "`.\n")));
  BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(absl::StrCat(dir, "/tuned.textproto"),
                                                   ex::TunedConfigText(tuning)));
  const bevel::Json json = {{"split", tuning.split},
                            {"windows", tuning.windows},
                            {"kalman_rts_tuned", RowsJson(tuning.kalman)},
                            {"lidar_fused", RowsJson(tuning.fused)},
                            {"best_kalman", tuning.best_kalman},
                            {"best_fused", tuning.best_fused}};
  BEVEL_ASSIGN_OR_RETURN(const std::string json_text, bevel::DumpJson(json, 2));
  BEVEL_RETURN_IF_ERROR(
      bevel::WriteFileAtomically(absl::StrCat(dir, "/tuning.json"), json_text + "\n"));
  BEVEL_RETURN_IF_ERROR(staged.Commit());
  std::printf("%s\n%s\nwrote %s: tuning.md, tuning.json, tuned.textproto, config.textproto\n",
              ex::TuningMarkdown(tuning).substr(0, 900).c_str(),
              ex::TunedConfigText(tuning).c_str(), out.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Tunes lidar_fused and kalman_rts_tuned on the validation split.\n"
                     "Usage: tune_baselines [--config=FILE] [--out=runs/tune_baselines]");
  return bevel::ExitWith(Run());
}
