// The README's main command: bevel end to end on the built-in synthetic dataset. Generates
// the mini dataset when absent, builds windows, runs the baselines, trains the CPU-sized
// residual model, evaluates every method on the held-out scenes with the same noisy boxes,
// and writes the report, windows.csv, figures and the checkpoint into the run directory.
//   bazel run //experiments:demo [-- --out=runs/demo] [--config=FILE] [--resume]
#include <chrono>
#include <cstdio>
#include <map>
#include <set>
#include <string>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "datasets/nuscenes/results.h"
#include "datasets/nuscenes/windows.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "experiments/detector_transfer.h"
#include "experiments/model_steps.h"
#include "experiments/pipeline.h"
#include "experiments/track_replay.h"
#include "tools/base/cli.h"
#include "tools/base/file.h"
#include "tools/base/json.h"
#include "tools/base/status_macros.h"

ABSL_FLAG(std::string, config, "",
          "ExperimentConfig text proto (default: experiments/configs/demo.textproto, the "
          "CPU-sized model on the synthetic mini dataset).");
ABSL_FLAG(std::string, out, "runs/demo",
          "Run directory (relative paths are taken from where `bazel run` was started).");
ABSL_FLAG(bool, resume, false,
          "Continue training from <out>/checkpoint.pt when it exists (same config).");

namespace {

using Clock = std::chrono::steady_clock;

absl::Status Run() {
  const Clock::time_point start = Clock::now();
  auto elapsed = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };
  namespace ex = bevel::experiments;
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_ASSIGN_OR_RETURN(
      ex::StartedRun run,
      ex::StartRun(absl::GetFlag(FLAGS_config), "experiments/configs/demo.textproto", out));
  ex::ExperimentConfig& config = run.config;
  const std::string& dir = run.dir.path();  // committed to `out` when the demo has succeeded

  std::fprintf(stderr, "[1/7 %5.0fs] data: %s/%s\n", elapsed(), config.data().dataroot().c_str(),
               config.data().version().c_str());
  BEVEL_ASSIGN_OR_RETURN(auto nusc, ex::LoadData(config.data()));
  std::fprintf(stderr, "[2/7 %5.0fs] windows\n", elapsed());
  BEVEL_ASSIGN_OR_RETURN(auto index, ex::PrepareWindows(*nusc, &config, dir));
  std::fprintf(stderr, "%s\n", bevel::nuscenes::WindowSummaryText(index).c_str());
  const std::string& split = ex::FinalSplit(config);
  std::fprintf(stderr, "[3/7 %5.0fs] baselines on %s\n", elapsed(), split.c_str());
  // Resolved once: the baselines, the model and transfer all get these windows' tracks.
  BEVEL_ASSIGN_OR_RETURN(auto windows, ex::ResolveSplit(*nusc, index, config, split));
  BEVEL_ASSIGN_OR_RETURN(auto results, ex::EvaluateBaselines(*nusc, windows, config));
  if (results.empty()) {
    return absl::FailedPreconditionError(absl::StrCat("no windows in split '", split,
                                                      "'; the windows built:\n",
                                                      bevel::nuscenes::WindowSummaryText(index)));
  }
  std::fprintf(stderr, "[4/7 %5.0fs] training the residual model\n", elapsed());
  BEVEL_ASSIGN_OR_RETURN(auto meta,
                         ex::TrainModel(*nusc, index, config, dir, absl::GetFlag(FLAGS_resume)));
  std::fprintf(stderr, "[5/7 %5.0fs] evaluating every method from the checkpoint\n", elapsed());
  const std::string checkpoint = absl::StrCat(dir, "/checkpoint.pt");
  BEVEL_ASSIGN_OR_RETURN(const ex::ModelOnWindows model,
                         ex::LoadModelOnWindows(*nusc, checkpoint, windows, ex::Threads(config)));
  BEVEL_RETURN_IF_ERROR(ex::AddModelEstimates(model, windows, ex::kModelName, &results));
  std::vector<std::string> methods = ex::BaselineNames(config);
  methods.push_back(ex::kModelName);
  std::fprintf(stderr, "[6/7 %5.0fs] detector transfer with the synthetic detector\n", elapsed());
  BEVEL_ASSIGN_OR_RETURN(
      const bevel::nuscenes::Results detections,
      bevel::synthetic::SyntheticDetections(*nusc, config.transfer().synthetic_detector()));
  BEVEL_RETURN_IF_ERROR(
      bevel::nuscenes::WriteResults(absl::StrCat(dir, "/detections.json"), detections));
  BEVEL_ASSIGN_OR_RETURN(auto transfer,
                         ex::RunTransfer(*nusc, config, model, windows, detections, dir));
  // The same detector as a tracker (its own ids, with identity switches), replayed through
  // the online refiner frame by frame with no annotation, then scored on the held-out scenes.
  std::fprintf(stderr, "[7/7 %5.0fs] tracking replay through the online refiner\n", elapsed());
  BEVEL_ASSIGN_OR_RETURN(
      const bevel::nuscenes::Results tracks,
      bevel::synthetic::SyntheticTracks(*nusc, config.transfer().synthetic_detector()));
  BEVEL_RETURN_IF_ERROR(bevel::nuscenes::WriteResults(absl::StrCat(dir, "/tracks.json"), tracks));
  ex::ReplayOptions replay;
  replay.refiner.num_threads = ex::Threads(config);
  ex::ReplaySummary summary;
  std::map<std::string, std::vector<std::string>> outcomes;
  BEVEL_ASSIGN_OR_RETURN(
      const bevel::nuscenes::Results refined_tracks,
      ex::RefineTracking(*nusc, tracks, checkpoint, replay, &summary, &outcomes));
  BEVEL_RETURN_IF_ERROR(
      bevel::nuscenes::WriteResults(absl::StrCat(dir, "/refined_tracks.json"), refined_tracks));
  std::set<std::string> eval_scenes;
  for (const auto& w : windows) eval_scenes.insert(w.window->scene_name());
  BEVEL_ASSIGN_OR_RETURN(
      const ex::TrackingScore tracking_score,
      ex::ScoreRefinedTracks(*nusc, tracks, refined_tracks, outcomes, eval_scenes,
                             config.windows().category(), 2.0,
                             {config.bootstrap_resamples(), 0.95, config.seed()}));
  const std::string tracking_markdown = absl::StrCat(
      "\n## Tracking replay (online refiner)\n\nThe synthetic detector as a tracker (",
      "`tracks.json`: its own track ids, identity switches at ",
      config.transfer().synthetic_detector().id_switch_probability(),
      " per keyframe), replayed scene by scene through the online refiner "
      "(`learning/refiner`, as `bazel run //tools:refine_tracks` does, reading no "
      "annotation); `refined_tracks.json` is the result.\n\n```\n",
      summary.ToText(), "```\n\nScored on the ", split, " scenes (", eval_scenes.size(),
      "), refined boxes matched to a ", config.windows().category(), " annotation within 2 m:\n\n",
      tracking_score.Markdown());
  const auto& last = meta.history(meta.history_size() - 1);
  const bevel::Json extra = {
      {"training",
       {{"epochs", meta.epochs_done()},
        {"optimizer_steps", meta.optimizer_steps()},
        {"final_train_loss", last.train_loss()},
        // NaN when training ran without a validation split.
        {"final_val_loss", bevel::FiniteOrNull(last.val_loss())}}},
      {"transfer", ex::TransferJson(transfer)},
      {"tracking_replay", {{"summary", summary.ToJson()}, {"score", tracking_score.ToJson()}}}};
  BEVEL_RETURN_IF_ERROR(ex::WriteReports(
      ex::EvaluateMethods(results, methods, config), results, config,
      absl::StrCat("bevel demo: ", config.data().version(), " ", split,
                   split == config.eval_split() ? " (also the per-epoch validation split)" : ""),
      dir, extra, ex::TransferMarkdown(transfer) + tracking_markdown));
  BEVEL_RETURN_IF_ERROR(ex::WriteFigures(results, methods, &meta, dir));
  BEVEL_RETURN_IF_ERROR(run.dir.Commit());
  BEVEL_RETURN_IF_ERROR(ex::PrintReport(out));
  std::printf(
      "done in %.0f s. Run directory %s: report.md, report.json, windows.csv, "
      "figures/, checkpoint.pt, detections.json, refined_results.json, tracks.json, "
      "refined_tracks.json, config.textproto\n",
      elapsed(), out.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Runs bevel end to end on the built-in synthetic dataset.\n"
                     "Usage: demo [--out=runs/demo] [--config=FILE] [--resume]");
  return bevel::ExitWith(Run());
}
