// Scores a checkpoint and the baselines on the held-out windows, with the same noisy boxes.
// With no --config, the experiment config stored in the checkpoint is used.
//   bazel run //experiments:evaluate -- --checkpoint=runs/demo/checkpoint.pt --out=DIR
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <deque>
#include <string>
#include <utility>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "estimation/evaluation.h"
#include "estimation/window_tracks.h"
#include "experiments/model_steps.h"
#include "experiments/offline_report.h"
#include "experiments/pipeline.h"
#include "learning/predictor.h"

ABSL_FLAG(std::string, checkpoint, "", "Checkpoint to evaluate (required).");
ABSL_FLAG(std::string, config, "",
          "ExperimentConfig text proto for the data, windows and noise (default: the one "
          "stored in the checkpoint).");
ABSL_FLAG(std::string, out, "runs/evaluate", "Run directory.");
ABSL_FLAG(std::string, online_checkpoint, "",
          "With offline windows (WindowConfig.num_future_frames > 0): a causal model, scored on "
          "the windows cut at their target (the same boxes up to it) as the model's online "
          "twin; offline.md pairs every method with its online one.");

namespace {

absl::Status Run() {
  namespace ex = bevel::experiments;
  const std::string checkpoint = bevel::ResolveUserPath(absl::GetFlag(FLAGS_checkpoint));
  if (checkpoint.empty()) return absl::InvalidArgumentError("--checkpoint is required");
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_ASSIGN_OR_RETURN(auto predictor, bevel::learning::Predictor::Load(checkpoint));
  const auto& meta = predictor->meta();
  std::string config_path = absl::GetFlag(FLAGS_config);
  std::string stored_config;  // a file outside the run directory, removed once read
  if (config_path.empty()) {
    const char* tmp = std::getenv("TMPDIR");
    stored_config = absl::StrCat(tmp != nullptr && tmp[0] != '\0' ? tmp : "/tmp",
                                 "/bevel-checkpoint-config.", ::getpid(), ".textproto");
    BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(stored_config, meta.run_config()));
    config_path = stored_config;
  }
  // The model and input config that run are the checkpoint's, whatever --config says: the run
  // directory records those.
  auto checkpoint_model = [&](ex::ExperimentConfig* c) {
    if (bevel::ToTextProto(c->model()) != bevel::ToTextProto(meta.model()) ||
        bevel::ToTextProto(c->input()) != bevel::ToTextProto(meta.input())) {
      std::fprintf(stderr,
                   "%s: its model and input config differ from %s's; evaluating (and "
                   "recording) the checkpoint's\n",
                   checkpoint.c_str(), config_path.c_str());
    }
    *c->mutable_model() = meta.model();
    *c->mutable_input() = meta.input();
  };
  absl::StatusOr<ex::OpenedRun> opened = ex::OpenRun(config_path, "", out, checkpoint_model);
  if (!stored_config.empty()) std::remove(stored_config.c_str());
  BEVEL_ASSIGN_OR_RETURN(ex::OpenedRun run, std::move(opened));
  auto& [config, nusc, index, staged] = run;
  const std::string& dir = staged.path();  // committed to `out` when the step has succeeded
  const std::string& split = ex::FinalSplit(config);
  const std::string online_checkpoint =
      bevel::ResolveUserPath(absl::GetFlag(FLAGS_online_checkpoint));
  const int future = config.windows().num_future_frames();
  if (!online_checkpoint.empty() && future == 0) {
    return absl::InvalidArgumentError(
        "--online_checkpoint needs offline windows (windows.num_future_frames > 0)");
  }
  BEVEL_ASSIGN_OR_RETURN(auto windows, ex::ResolveSplit(*nusc, index, config, split));
  BEVEL_ASSIGN_OR_RETURN(auto results, ex::EvaluateBaselines(*nusc, windows, config));
  if (results.empty()) {
    return absl::FailedPreconditionError(absl::StrCat("no windows in split '", split, "'"));
  }
  BEVEL_ASSIGN_OR_RETURN(const ex::ModelOnWindows model,
                         ex::LoadModelOnWindows(*nusc, checkpoint, windows, ex::Threads(config)));
  BEVEL_RETURN_IF_ERROR(ex::AddModelEstimates(model, windows, ex::kModelName, &results));
  std::vector<std::string> methods = ex::BaselineNames(config);
  methods.push_back(ex::kModelName);
  if (!online_checkpoint.empty()) {
    std::deque<bevel::nuscenes::Window> cut_protos;
    const auto cut = bevel::estimation::CutAtTargets(windows, &cut_protos);
    BEVEL_ASSIGN_OR_RETURN(
        const ex::ModelOnWindows online,
        ex::LoadModelOnWindows(*nusc, online_checkpoint, cut, ex::Threads(config)));
    const std::string name = absl::StrCat(ex::kModelName, bevel::estimation::kOnlineSuffix);
    BEVEL_RETURN_IF_ERROR(ex::AddModelEstimates(online, cut, name, &results));
    methods.push_back(name);
  }
  BEVEL_RETURN_IF_ERROR(ex::WriteReports(
      ex::EvaluateMethods(results, methods, config), results, config,
      absl::StrCat("Evaluation of ", checkpoint, " on ", config.data().version(), " ", split),
      dir));
  BEVEL_RETURN_IF_ERROR(ex::WriteFigures(results, methods, &meta, dir));
  if (future > 0) {
    BEVEL_ASSIGN_OR_RETURN(const std::string md,
                           ex::WriteOfflineReport(results, methods, ex::EvaluationOptions(config),
                                                  config.windows().num_frames(), future, dir));
    std::printf("%s\n", md.c_str());
  }
  BEVEL_RETURN_IF_ERROR(staged.Commit());
  BEVEL_RETURN_IF_ERROR(ex::PrintReport(out));
  std::printf("wrote %s: report.md, report.json, windows.csv, figures/%s\n", out.c_str(),
              future > 0 ? ", offline.md" : "");
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Evaluates a checkpoint against FD, Kalman + RTS and the Ceres fits.\n"
                     "Usage: evaluate --checkpoint=FILE [--config=FILE] [--out=DIR]");
  return bevel::ExitWith(Run());
}
