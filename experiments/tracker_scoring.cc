#include "experiments/tracker_scoring.h"

#include <cstdio>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "estimation/estimators.h"
#include "experiments/model_steps.h"
#include "experiments/pipeline.h"
#include "experiments/tracker_training.h"
#include "tools/base/status_macros.h"
#include "tools/base/textproto.h"

namespace bevel::experiments {

bool PassesPaperFilter(const nuscenes::WindowConfig& windows,
                       const estimation::WindowResult& result) {
  const double speed_mps = result.label.norm();
  const estimation::TrackFrame& last = result.noisy.back();
  const double distance_m = (Eigen::Vector2d(last.box.x, last.box.y) - last.ego_xy).norm();
  return speed_mps >= windows.min_speed_mps() && speed_mps <= windows.max_speed_mps() &&
         distance_m <= windows.max_distance_m();
}

absl::StatusOr<TrackerScoring> ScoreOnTrackerOutput(
    const nuscenes::NuScenes& nusc, const ExperimentConfig& config,
    const nuscenes::Results& tracking, const std::string& split,
    const std::vector<std::pair<std::string, std::string>>& models) {
  ExperimentConfig c = config;
  FillScalarDefaults(c.mutable_tracker_training());
  // T keyframes of the box's own track: every method gets its whole window.
  c.mutable_input()->set_min_frames(c.input().num_frames());
  TrackerScoring out;
  BEVEL_ASSIGN_OR_RETURN(out.windows, TrackerTrainingWindows(nusc, c, tracking, split));
  if (out.windows.tracks.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "no tracker windows to score: ", TrackerWindowSummaryText(split, out.windows.summary)));
  }
  BEVEL_ASSIGN_OR_RETURN(out.results, EvaluateBaselines(nusc, out.windows.tracks, config));
  int64_t no_velocity = 0;
  for (size_t i = 0; i < out.results.size(); ++i) {
    const estimation::Track& input = out.windows.tracks[i].input;
    Eigen::Vector2d v = input.back().velocity_mps;
    if (!v.allFinite()) {  // a tracker that gave none: its boxes' finite difference
      v = estimation::FiniteDifference(input);
      ++no_velocity;
    }
    out.results[i].estimates[kTrackerMethod] = v;
  }
  if (no_velocity > 0) {
    std::fprintf(stderr, "  %lld tracked boxes had no tracker velocity: scored with their FD\n",
                 static_cast<long long>(no_velocity));
  }
  out.methods = BaselineNames(config);
  out.methods.push_back(kTrackerMethod);
  estimation::EvaluateOptions options = EvaluationOptions(config);
  options.classical = out.methods;  // the tracker's own velocity is a rival too
  for (const auto& [name, checkpoint] : models) {
    BEVEL_ASSIGN_OR_RETURN(
        const ModelOnWindows model,
        LoadModelOnWindows(nusc, checkpoint, out.windows.tracks, Threads(config)));
    BEVEL_RETURN_IF_ERROR(AddModelEstimates(model, out.windows.tracks, name, &out.results));
    out.methods.push_back(name);
  }
  for (const estimation::WindowResult& r : out.results) {
    if (PassesPaperFilter(config.windows(), r)) out.filtered.push_back(r);
  }
  out.all_report = estimation::Evaluate(out.results, out.methods, options);
  // A small dataset may have none: its report is then empty.
  if (!out.filtered.empty()) {
    out.filtered_report = estimation::Evaluate(out.filtered, out.methods, options);
  }
  return out;
}

std::vector<estimation::WindowTracks> WithFilterVelocities(
    const std::vector<estimation::WindowTracks>& windows,
    const estimation::EstimatorConfig& estimators) {
  std::vector<estimation::WindowTracks> out = windows;
  for (estimation::WindowTracks& w : out) {
    for (size_t k = 1; k < w.input.size(); ++k) {
      const estimation::Track so_far(w.input.begin(), w.input.begin() + k + 1);
      w.input[k].velocity_mps = estimation::KalmanRtsStates(estimators, so_far).back().tail<2>();
    }
  }
  return out;
}

std::string NoiseTableMarkdown(const std::vector<NoiseRow>& rows,
                               const std::vector<NoiseColumn>& columns) {
  std::string md = "| Trained on \\ tested on |";
  std::string rule = "|---|";
  for (const NoiseColumn& c : columns) {
    absl::StrAppend(&md, " ", c.label, " |");
    rule += "---|";
  }
  absl::StrAppend(&md, "\n", rule, "\n| best classical method |");
  for (const NoiseColumn& c : columns) {
    if (c.report->reference.empty()) {
      md += " no windows |";
      continue;
    }
    double mean = 0;
    for (const auto& m : c.report->methods) {
      if (m.name == c.report->reference) mean = m.all.mean;
    }
    absl::StrAppendFormat(&md, " %s %.3f |", c.report->reference, mean);
  }
  md += "\n";
  for (const NoiseRow& r : rows) {
    absl::StrAppend(&md, "| ", r.label, " |");
    for (const NoiseColumn& c : columns) {
      const estimation::MethodReport* m = nullptr;
      const estimation::PairedDifference* d = nullptr;
      double ref_mean = 0;
      for (const auto& x : c.report->methods) {
        if (x.name == r.method) m = &x;
        if (x.name == c.report->reference) ref_mean = x.all.mean;
      }
      for (const auto& x : c.report->paired) {
        if (x.method == r.method) d = &x;
      }
      if (m == nullptr || d == nullptr) {
        md += " not scored |";
        continue;
      }
      absl::StrAppendFormat(
          &md, " %.3f; %+.3f [%+.3f, %+.3f], scenes [%+.3f, %+.3f], %+.0f %% (%s) |", m->all.mean,
          d->mean_mps, d->ci.lo, d->ci.hi, d->scene_ci.lo, d->scene_ci.hi,
          100 * d->mean_mps / ref_mean, estimation::ShortVerdict(*d));
    }
    md += "\n";
  }
  return md;
}

}  // namespace bevel::experiments
