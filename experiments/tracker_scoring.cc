#include "experiments/tracker_scoring.h"

#include <cstdio>
#include <limits>
#include <optional>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/file.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/windows.h"
#include "estimation/estimators.h"
#include "estimation/window_tracks.h"
#include "experiments/model_steps.h"
#include "experiments/pipeline.h"
#include "experiments/tracker_training.h"
#include "learning/predictor.h"

namespace bevel::experiments {

bool PassesPaperFilter(const nuscenes::WindowConfig& windows,
                       const estimation::WindowResult& result) {
  const double speed_mps = result.label.norm();
  const estimation::TrackFrame& target =
      result.noisy[estimation::TargetIndex(result.noisy, result.target_frame)];
  const double distance_m = (Eigen::Vector2d(target.box.x, target.box.y) - target.ego_xy).norm();
  return speed_mps >= windows.min_speed_mps() && speed_mps <= windows.max_speed_mps() &&
         distance_m <= windows.max_distance_m();
}

namespace {

// Adds each model's estimates to `out->results` (the baselines' on `windows`), then scores
// every window and the paper's filtered ones, `classical` the rivals.
absl::Status ScoreBothWays(const nuscenes::NuScenes& nusc, const ExperimentConfig& config,
                           const std::vector<estimation::WindowTracks>& windows,
                           const std::vector<std::string>& classical,
                           const std::vector<std::pair<std::string, std::string>>& models,
                           ScoredBothWays* out, const std::vector<std::string>& others = {}) {
  out->methods = classical;
  for (const auto& [name, checkpoint] : models) {
    // One model's dataset at a time: each holds every window's tensors.
    BEVEL_ASSIGN_OR_RETURN(const ModelOnWindows model,
                           LoadModelOnWindows(nusc, checkpoint, windows, Threads(config)));
    BEVEL_RETURN_IF_ERROR(AddModelEstimates(model, windows, name, &out->results));
    out->methods.push_back(name);
  }
  out->methods.insert(out->methods.end(), others.begin(), others.end());
  out->classical = classical;
  EvaluateBothWays(config, out);
  return absl::OkStatus();
}

}  // namespace

void EvaluateBothWays(const ExperimentConfig& config, ScoredBothWays* out) {
  estimation::EvaluateOptions options = EvaluationOptions(config);
  options.classical = out->classical;
  out->filtered.clear();
  for (const estimation::WindowResult& r : out->results) {
    if (PassesPaperFilter(config.windows(), r)) out->filtered.push_back(r);
  }
  out->all_report = estimation::Evaluate(out->results, out->methods, options);
  // A small dataset may have none: its report is then empty.
  out->filtered_report = estimation::Report();
  if (!out->filtered.empty()) {
    out->filtered_report = estimation::Evaluate(out->filtered, out->methods, options);
  }
}

nuscenes::WindowConfig UnfilteredWindowConfig(const nuscenes::WindowConfig& windows,
                                              const std::string& split) {
  nuscenes::WindowConfig c = windows;
  c.set_min_speed_mps(0);
  c.set_max_speed_mps(std::numeric_limits<double>::infinity());
  c.set_min_visible_cameras(0);
  c.clear_build_splits();
  c.add_build_splits(split);
  return c;
}

absl::StatusOr<UnfilteredScoring> ScoreUnfilteredWindows(
    const nuscenes::NuScenes& nusc, const ExperimentConfig& config, const std::string& split,
    const std::vector<std::pair<std::string, std::string>>& models) {
  BEVEL_ASSIGN_OR_RETURN(
      const nuscenes::WindowIndex index,
      nuscenes::BuildWindows(nusc, UnfilteredWindowConfig(config.windows(), split)));
  UnfilteredScoring out;
  out.summary = nuscenes::WindowSummaryText(index);
  if (index.windows().empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("no unfiltered windows to score on ", split, ":\n", out.summary));
  }
  BEVEL_ASSIGN_OR_RETURN(const std::vector<estimation::WindowTracks> windows,
                         ResolveSplit(nusc, index, config, split));
  BEVEL_ASSIGN_OR_RETURN(out.results, EvaluateBaselines(nusc, windows, config));
  BEVEL_RETURN_IF_ERROR(ScoreBothWays(nusc, config, windows, BaselineNames(config), models, &out));
  return out;
}

absl::Status WriteScoredBothWays(const ScoredBothWays& scoring, const ExperimentConfig& config,
                                 const std::string& title, const std::string& dir,
                                 const std::string& about) {
  BEVEL_RETURN_IF_ERROR(MakeDirectories(absl::StrCat(dir, "/all")));
  if (!scoring.filtered.empty()) {
    BEVEL_RETURN_IF_ERROR(WriteReports(scoring.filtered_report, scoring.filtered, config,
                                       absl::StrCat(title, ", the paper's filter at scoring"), dir,
                                       Json::object(), about));
  }
  return WriteReports(scoring.all_report, scoring.results, config,
                      absl::StrCat(title, ", every window"), absl::StrCat(dir, "/all"),
                      Json::object(), about);
}

absl::StatusOr<estimation::TrackerWindows> ScoringTrackerWindows(const nuscenes::NuScenes& nusc,
                                                                 const ExperimentConfig& config,
                                                                 const nuscenes::Results& tracking,
                                                                 const std::string& split) {
  ExperimentConfig c = config;
  FillScalarDefaults(c.mutable_tracker_training());
  // T keyframes of the box's own track: every method gets its whole window.
  c.mutable_input()->set_min_frames(c.input().num_frames());
  BEVEL_ASSIGN_OR_RETURN(estimation::TrackerWindows windows,
                         TrackerTrainingWindows(nusc, c, tracking, split));
  if (windows.tracks.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "no tracker windows to score: ", TrackerWindowSummaryText(split, windows.summary)));
  }
  return windows;
}

absl::StatusOr<TrackerScoring> ScoreOnTrackerOutput(
    const nuscenes::NuScenes& nusc, const ExperimentConfig& config,
    const nuscenes::Results& tracking, const std::string& split,
    const std::vector<std::pair<std::string, std::string>>& models,
    const std::vector<TrackingFileMethod>& files) {
  TrackerScoring out;
  BEVEL_ASSIGN_OR_RETURN(out.windows, ScoringTrackerWindows(nusc, config, tracking, split));
  BEVEL_ASSIGN_OR_RETURN(out.results, EvaluateBaselines(nusc, out.windows.tracks, config));
  int64_t no_velocity = 0;
  for (size_t i = 0; i < out.results.size(); ++i) {
    const estimation::Track& input = out.windows.tracks[i].input;
    const int target = estimation::TargetOf(out.windows.tracks[i]);
    Eigen::Vector2d v = input[target].velocity_mps;
    if (!v.allFinite()) {  // a tracker that gave none: its boxes' finite difference
      v = estimation::FiniteDifference(input, target);
      ++no_velocity;
    }
    out.results[i].estimates[kTrackerMethod] = v;
  }
  if (no_velocity > 0) {
    std::fprintf(stderr, "  %lld tracked boxes had no tracker velocity: scored with their FD\n",
                 static_cast<long long>(no_velocity));
  }
  std::vector<std::string> classical = BaselineNames(config);
  classical.push_back(kTrackerMethod);  // the tracker's own velocity is a rival too
  std::vector<std::string> others;
  for (const TrackingFileMethod& f : files) {
    BEVEL_RETURN_IF_ERROR(AddTrackingFileEstimates(
        nusc, out.windows, nuscenes::DetectionNameOf(config.windows().category()), f.name,
        *f.results, config.windows().reference_channel(), &out.results));
    (f.classical ? classical : others).push_back(f.name);
  }
  BEVEL_RETURN_IF_ERROR(
      ScoreBothWays(nusc, config, out.windows.tracks, classical, models, &out, others));
  return out;
}

absl::Status AddTrackingFileEstimates(const nuscenes::NuScenes& nusc,
                                      const estimation::TrackerWindows& windows,
                                      const std::string& tracking_name, const std::string& name,
                                      const nuscenes::Results& file,
                                      const std::string& reference_channel,
                                      std::vector<estimation::WindowResult>* results) {
  for (size_t i = 0; i < windows.tracks.size(); ++i) {
    const nuscenes::Window& w = *windows.tracks[i].window;
    const std::string& sample_token = w.frames(nuscenes::TargetFrameOf(w)).sample_token();
    const auto boxes = file.boxes.find(sample_token);
    const nuscenes::ResultBox* box = nullptr;
    if (boxes != file.boxes.end()) {
      for (const nuscenes::ResultBox& b : boxes->second) {
        if (b.name == tracking_name && b.tracking_id == windows.track_ids[i]) box = &b;
      }
    }
    if (box == nullptr) {
      return absl::NotFoundError(absl::StrCat(file.source, " (", name, "): sample ", sample_token,
                                              " has no ", tracking_name, " of tracking_id \"",
                                              windows.track_ids[i], "\" (window ", w.id(), ")"));
    }
    BEVEL_ASSIGN_OR_RETURN(const nuscenes::Token token, nuscenes::Token::Parse(sample_token));
    const int32_t sample = nusc.FindSample(token);
    const int32_t sd =
        sample == nuscenes::kNone ? nuscenes::kNone : nusc.SampleDataOf(sample, reference_channel);
    if (sd == nuscenes::kNone) {
      return absl::NotFoundError(
          absl::StrCat("sample ", sample_token, " has no ", reference_channel));
    }
    const nuscenes::EgoPose& ego = nusc.ego_poses()[nusc.sample_data()[sd].ego_pose];
    // The planar rotation into the ego frame, from the images of the global axes.
    Eigen::Matrix2d R;
    R.col(0) = nuscenes::VectorToEgo({1, 0, 0}, ego).head<2>();
    R.col(1) = nuscenes::VectorToEgo({0, 1, 0}, ego).head<2>();
    estimation::WindowResult& r = (*results)[i];
    r.estimates[name] = R * Eigen::Vector2d(box->velocity[0], box->velocity[1]);
    if (box->velocity_covariance.has_value()) {
      const std::array<double, 3>& c = *box->velocity_covariance;
      Eigen::Matrix2d cov;
      cov << c[0], c[1], c[1], c[2];
      r.covariances[name] = R * cov * R.transpose();
    }
  }
  return absl::OkStatus();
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

absl::Status AddModelsOnNoiseWindows(const nuscenes::NuScenes& nusc, const ExperimentConfig& config,
                                     const std::vector<estimation::WindowTracks>& windows,
                                     const std::vector<std::pair<std::string, std::string>>& models,
                                     std::vector<estimation::WindowResult>* results,
                                     std::vector<std::string>* methods) {
  std::optional<std::vector<estimation::WindowTracks>> with_velocity;  // made when first needed
  for (const auto& [name, checkpoint] : models) {
    BEVEL_ASSIGN_OR_RETURN(auto predictor, learning::Predictor::Load(checkpoint));
    const std::vector<estimation::WindowTracks>* given = &windows;
    if (predictor->meta().model().prior() == learning::ModelConfig::DETECTOR) {
      if (!with_velocity) with_velocity = WithFilterVelocities(windows, config.estimators());
      given = &*with_velocity;
    }
    BEVEL_ASSIGN_OR_RETURN(
        const ModelOnWindows model,
        ModelOnWindowsOf(nusc, checkpoint, std::move(predictor), *given, Threads(config)));
    BEVEL_RETURN_IF_ERROR(AddModelEstimates(model, *given, name, results));
    methods->push_back(name);
  }
  return absl::OkStatus();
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
