// Post-hoc calibration of a model's covariance (ModelConfig.uncertainty): the temperature s^2
// and the predictive distribution's shape (a Gaussian or a Student t) that make its covariances
// fit its errors (estimation/calibration.h FitPredictive), fitted by maximum likelihood on val's
// windows of a grade's tracker output, never on test. Writes the checkpoint again with
// CheckpointMeta.covariance_scale multiplied by s^2 and velocity_dof set (the velocities are
// unchanged), and the calibration on val before and after.
//   bazel run //experiments:calibrate --
//   --config=experiments/configs/issue31/lidar_covariance_seed1.textproto
//       --grade=lidar --checkpoint=runs/i46/lidar_covariance/checkpoint.pt
//       --out=runs/i46/lidar_calibrated
#include <cstdio>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "estimation/calibration.h"
#include "experiments/figures.h"
#include "experiments/grade_replay.h"
#include "experiments/model_steps.h"
#include "experiments/pipeline.h"
#include "experiments/tracker_scoring.h"
#include "learning/checkpoint.h"
#include "learning/model.h"

ABSL_FLAG(std::string, config, "",
          "ExperimentConfig text proto for the data, windows and detector (default: "
          "experiments/configs/bench.textproto).");
ABSL_FLAG(std::string, grade, "lidar", "The synthetic detector grade whose tracks are scored.");
ABSL_FLAG(std::string, checkpoint, "", "The model, with a covariance head (required).");
ABSL_FLAG(std::string, split, "", "The scenes it is fitted on (default: the config's eval_split).");
ABSL_FLAG(std::string, out, "runs/calibrate",
          "Run directory: checkpoint.pt (calibrated), calibration.md, calibration.json, "
          "figures/reliability.png.");

namespace {

namespace ex = bevel::experiments;
namespace est = bevel::estimation;

constexpr char kRaw[] = "model";
constexpr char kGaussian[] = "model_temperature";
constexpr char kCalibrated[] = "model_calibrated";

absl::Status Run() {
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  const std::string checkpoint = bevel::ResolveUserPath(absl::GetFlag(FLAGS_checkpoint));
  if (absl::GetFlag(FLAGS_checkpoint).empty()) {
    return absl::InvalidArgumentError("--checkpoint is required");
  }
  BEVEL_ASSIGN_OR_RETURN(const bevel::learning::CheckpointMeta probe,
                         bevel::learning::ReadCheckpointMeta(checkpoint));
  if (!probe.model().uncertainty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(checkpoint, ": the model has no covariance head (ModelConfig.uncertainty)"));
  }
  BEVEL_ASSIGN_OR_RETURN(
      ex::OpenedRun run,
      ex::OpenRun(absl::GetFlag(FLAGS_config), "experiments/configs/bench.textproto", out));
  auto& [config, nusc, index, staged] = run;
  const std::string split =
      absl::GetFlag(FLAGS_split).empty() ? config.eval_split() : absl::GetFlag(FLAGS_split);
  if (split == ex::FinalSplit(config)) {
    return absl::InvalidArgumentError(
        absl::StrCat("--split ", split, " is the final evaluation's: fit on val"));
  }
  BEVEL_ASSIGN_OR_RETURN(
      const bevel::nuscenes::Results tracking,
      ex::GradeTracks(*nusc, absl::GetFlag(FLAGS_grade), config.transfer().synthetic_detector()));
  BEVEL_ASSIGN_OR_RETURN(const est::TrackerWindows windows,
                         ex::ScoringTrackerWindows(*nusc, config, tracking, split));
  std::vector<est::WindowResult> results(windows.tracks.size());
  for (size_t i = 0; i < results.size(); ++i) {
    results[i].window_id = windows.tracks[i].window->id();
    results[i].instance_token = windows.tracks[i].window->instance_token();
    results[i].label = windows.tracks[i].label;
    ex::SetAnnotationState(*nusc, *windows.tracks[i].window, &results[i]);
  }
  {
    BEVEL_ASSIGN_OR_RETURN(
        const ex::ModelOnWindows model,
        ex::LoadModelOnWindows(*nusc, checkpoint, windows.tracks, ex::Threads(config)));
    BEVEL_RETURN_IF_ERROR(ex::AddModelEstimates(model, windows.tracks, kRaw, &results));
  }
  // The Gaussian's temperature alone, and the shape and temperature of the likeliest predictive
  // distribution (a Student t where the errors' tails are heavier), which the checkpoint keeps.
  const double gaussian_s2 = est::FitTemperature(results, kRaw);
  const est::PredictiveFit fit = est::FitPredictive(results, kRaw);
  if (!(fit.s2 > 0) || !std::isfinite(fit.s2)) {
    return absl::FailedPreconditionError(
        absl::StrCat("no temperature: the model gave no usable covariance on ", split));
  }
  est::AddScaledMethod(kRaw, kGaussian, gaussian_s2, &results);
  est::AddScaledMethod(kRaw, kCalibrated, fit.s2, &results);
  const std::vector<double> speed_edges = {0, 0.5, 2, 5, 10};
  const std::vector<est::CalibrationReport> reports = {
      est::Calibrate(results, kRaw, speed_edges), est::Calibrate(results, kGaussian, speed_edges),
      est::Calibrate(results, kCalibrated, speed_edges, fit.dof)};

  bevel::learning::CheckpointMeta meta;
  BEVEL_ASSIGN_OR_RETURN(auto model, bevel::learning::LoadCheckpoint(checkpoint, &meta));
  const double s2 = fit.s2;
  meta.set_covariance_scale(meta.covariance_scale() * s2);
  meta.set_velocity_dof(fit.dof);
  const std::string dir = staged.path();
  BEVEL_RETURN_IF_ERROR(
      bevel::learning::SaveCheckpoint(dir + "/checkpoint.pt", meta, model, nullptr));
  const std::string text = absl::StrFormat(
      "# Calibration of %s on %s (%s grade tracker, %zu windows)\n\n"
      "`model` is the raw covariance; `model_temperature` it times the Gaussian temperature "
      "%.4f; `model_calibrated` the likeliest predictive distribution: %s with the covariance "
      "times %.4f (NLL %.4f per window). The checkpoint keeps the last (covariance_scale %.4f, "
      "velocity_dof %g).\n\n%s",
      checkpoint, split, absl::GetFlag(FLAGS_grade), results.size(), gaussian_s2,
      fit.dof > 0 ? absl::StrFormat("a Student t of %g degrees of freedom", fit.dof)
                  : std::string("a Gaussian"),
      s2, fit.nll, meta.covariance_scale(), meta.velocity_dof(), est::CalibrationMarkdown(reports));
  BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(dir + "/calibration.md", text));
  BEVEL_RETURN_IF_ERROR(bevel::WriteJsonAtomically(dir + "/calibration.json",
                                                   {{"checkpoint", checkpoint},
                                                    {"split", split},
                                                    {"gaussian_temperature", gaussian_s2},
                                                    {"temperature", s2},
                                                    {"velocity_dof", fit.dof},
                                                    {"covariance_scale", meta.covariance_scale()},
                                                    {"reports", est::CalibrationJson(reports)}}));
  BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(dir + "/calibration_windows.csv",
                                                   est::CalibrationCsv(results, {kRaw})));
  BEVEL_RETURN_IF_ERROR(bevel::MakeDirectories(dir + "/figures"));
  BEVEL_RETURN_IF_ERROR(
      ex::PlotReliability(reports, kCalibrated, dir + "/figures/reliability.png"));
  BEVEL_RETURN_IF_ERROR(staged.Commit());
  std::printf("%s\nwrote %s/checkpoint.pt\n", text.c_str(), out.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Fits a covariance model's temperature on val and writes it calibrated.\n"
                     "Usage: calibrate --checkpoint=CKPT [--grade=lidar] [--config=FILE] "
                     "[--split=val] [--out=DIR]");
  return bevel::ExitWith(Run());
}
