#include "experiments/detector_transfer.h"

#include <cmath>
#include <cstdio>
#include <functional>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/file.h"
#include "base/fnv.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/sweeps.h"
#include "estimation/detector_matching.h"
#include "estimation/estimators.h"
#include "estimation/evaluation.h"
#include "experiments/model_steps.h"
#include "experiments/pipeline.h"
#include "learning/predictor.h"
#include "learning/trainer.h"

namespace bevel::experiments {
namespace {

double MeanError(const std::vector<Eigen::Vector2d>& estimates,
                 const std::vector<Eigen::Vector2d>& labels) {
  std::vector<double> errors;
  for (size_t i = 0; i < estimates.size(); ++i) errors.push_back((estimates[i] - labels[i]).norm());
  return estimation::Stats(std::move(errors)).mean;
}

bool HeldOut(const std::string& instance_token, const TransferConfig& config) {
  // FNV-1a of the token and the seed: a split by instance that does not depend on order.
  Fnv1a64 hash(config.split_seed());
  hash.Mix(instance_token.data(), instance_token.size());
  return (hash.value() >> 11) * 0x1.0p-53 < config.holdout_fraction();
}

}  // namespace

namespace {

// Matched windows of one half of the instances.
struct Half {
  std::vector<size_t> rows;  // into the run's evaluation windows (and the model's dataset)
  std::vector<estimation::Track> tracks;
  std::vector<const estimation::DetectorWindow*> matched;
};

// Fine-tuning and held-out halves, split by instance.
std::pair<Half, Half> SplitByInstance(const std::vector<estimation::DetectorWindow>& matched,
                                      const TransferConfig& tc) {
  Half tune, held;
  for (const auto& dw : matched) {
    Half& half = HeldOut(dw.window->instance_token(), tc) ? held : tune;
    half.rows.push_back(dw.resolved);
    half.tracks.push_back(dw.boxes);
    half.matched.push_back(&dw);
  }
  return {std::move(tune), std::move(held)};
}

// The pretrained model fine-tuned on the detector's boxes of `tune` (BEV and crop encoders
// frozen), validated on `held`; saved to `path`.
absl::StatusOr<std::unique_ptr<learning::Predictor>> FineTune(
    const learning::Predictor& pretrained, const std::string& checkpoint,
    const ExperimentConfig& config, const learning::WindowDataset& tune, const Half& tune_half,
    const learning::WindowDataset& held, const Half& held_half, const std::string& path) {
  const TransferConfig& tc = config.transfer();
  learning::TrainSetup setup;
  setup.meta = pretrained.meta();
  learning::TrainConfig& train = *setup.meta.mutable_train();
  train.set_epochs(tc.finetune_epochs());
  train.set_learning_rate(tc.finetune_learning_rate());
  train.clear_freeze();
  train.add_freeze("bev_encoder");
  train.add_freeze("crop_encoder");
  setup.meta.set_run_config(ToTextProto(config));
  setup.init_checkpoint = checkpoint;
  setup.train_tracks = &tune_half.tracks;
  setup.val_tracks = &held_half.tracks;
  setup.show_progress = false;
  setup.checkpoint_path = path;
  BEVEL_RETURN_IF_ERROR(learning::Train(setup, tune, &held).status());
  return learning::Predictor::Load(path);
}

// Every window's final box gets the model's velocity, in the global frame.
absl::Status Refine(const nuscenes::NuScenes& nusc, const ExperimentConfig& config,
                    const learning::Predictor& model, const learning::WindowDataset& data,
                    const Half& half, nuscenes::Results* refined) {
  BEVEL_ASSIGN_OR_RETURN(const auto v, model.PredictTracks(data, half.tracks));
  for (size_t i = 0; i < half.matched.size(); ++i) {
    const auto& [sample, box] = half.matched[i]->matched.back();
    const int32_t s = nusc.FindSample(*nuscenes::Token::Parse(sample));
    const int32_t sd = nusc.SampleDataOf(s, config.windows().reference_channel());
    const geometry::RigidTransform global_from_ego =
        nuscenes::GlobalFromEgo(nusc, nusc.sample_data()[sd]);
    const Eigen::Vector3d vg =
        global_from_ego.rotation() * Eigen::Vector3d(v[i].x(), v[i].y(), 0.0);
    refined->boxes[sample][box].velocity = {vg.x(), vg.y()};
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::vector<TransferRow>> RunTransfer(
    const nuscenes::NuScenes& nusc, const ExperimentConfig& config, const ModelOnWindows& model,
    const std::vector<estimation::WindowTracks>& windows, const nuscenes::Results& results,
    const std::string& out_dir) {
  if (config.windows().num_future_frames() > 0) {
    return absl::UnimplementedError(
        "WindowConfig.num_future_frames: detector transfer matches causal windows only (the "
        "detector's boxes are moved into the last keyframe's ego frame); set it to 0");
  }
  const TransferConfig& tc = config.transfer();  // resolved by LoadExperimentConfig
  const learning::Predictor* predictor = model.predictor.get();
  const std::string& checkpoint = model.checkpoint;
  std::vector<TransferRow> rows;
  nuscenes::Results refined = results;
  for (int t = 0; t < tc.thresholds_m_size(); ++t) {
    estimation::MatchConfig match;
    match.detection_class = tc.detection_class();
    match.min_score = tc.min_score();
    match.threshold_m = tc.thresholds_m(t);
    estimation::MatchSummary summary;
    BEVEL_ASSIGN_OR_RETURN(
        auto matched, estimation::MatchWindows(nusc, windows, results, match,
                                               config.windows().reference_channel(), &summary));
    TransferRow row;
    row.threshold_m = match.threshold_m;
    row.target_frames = summary.target_frames;
    row.matched_frames = summary.matched_frames;
    row.complete_windows = summary.complete_windows;
    const auto [tune_half, held_half] = SplitByInstance(matched, tc);
    std::fprintf(stderr,
                 "  transfer at %.0f m: %lld of %lld target frames matched, %lld complete "
                 "windows (%zu to fine-tune on, %zu held out)\n",
                 match.threshold_m, static_cast<long long>(row.matched_frames),
                 static_cast<long long>(row.target_frames),
                 static_cast<long long>(row.complete_windows), tune_half.rows.size(),
                 held_half.rows.size());
    if (held_half.rows.empty() || tune_half.rows.empty()) {
      // Nothing is scored without both halves: windows stays 0, the errors NaN.
      row.pretrained_mps = row.finetuned_mps = row.detector_mps = row.fd_mps = row.kalman_rts_mps =
          std::nan("");
      rows.push_back(row);
      continue;
    }
    row.windows = static_cast<int64_t>(held_half.rows.size());
    // Both halves are views of the run's one evaluation dataset: no keyframe is rasterized again.
    BEVEL_ASSIGN_OR_RETURN(auto held, model.data->Subset(held_half.rows));
    BEVEL_ASSIGN_OR_RETURN(auto tune, model.data->Subset(tune_half.rows));
    // The held-out half scored with every velocity at hand.
    std::vector<Eigen::Vector2d> labels, detector, fd, kalman;
    for (size_t i = 0; i < held_half.rows.size(); ++i) {
      labels.push_back(held->window(i).label);
      detector.push_back(held_half.matched[i]->detector_velocity);
      fd.push_back(estimation::FiniteDifference(held_half.tracks[i]));
      kalman.push_back(
          estimation::KalmanRtsStates(config.estimators(), held_half.tracks[i]).back().tail<2>());
    }
    BEVEL_ASSIGN_OR_RETURN(const auto pretrained,
                           predictor->PredictTracks(*held, held_half.tracks));
    row.pretrained_mps = MeanError(pretrained, labels);
    row.detector_mps = MeanError(detector, labels);
    row.fd_mps = MeanError(fd, labels);
    row.kalman_rts_mps = MeanError(kalman, labels);
    BEVEL_ASSIGN_OR_RETURN(
        auto tuned, FineTune(*predictor, checkpoint, config, *tune, tune_half, *held, held_half,
                             absl::StrCat(out_dir, "/transfer_",
                                          absl::StrFormat("%g", match.threshold_m), "m.pt")));
    BEVEL_ASSIGN_OR_RETURN(const auto finetuned, tuned->PredictTracks(*held, held_half.tracks));
    row.finetuned_mps = MeanError(finetuned, labels);
    rows.push_back(row);
    if (t == 0) {
      // The refined results file: the first threshold's fine-tuned velocities.
      BEVEL_RETURN_IF_ERROR(Refine(nusc, config, *tuned, *held, held_half, &refined));
      BEVEL_RETURN_IF_ERROR(Refine(nusc, config, *tuned, *tune, tune_half, &refined));
    }
  }
  BEVEL_RETURN_IF_ERROR(
      nuscenes::WriteResults(absl::StrCat(out_dir, "/refined_results.json"), refined));
  return rows;
}

std::string TransferMarkdown(const std::vector<TransferRow>& rows) {
  std::string out =
      "## Detector transfer (held-out instances)\n\n"
      "Mean vector error in m/s on windows of T consecutive matched frames, boxes and FD prior "
      "from the detector. Fine-tuned: BEV and crop encoders frozen, trained on the other "
      "instances.\n\n"
      "| Threshold | Target frames | Matched | Complete windows | Held-out windows | Pretrained "
      "| Fine-tuned | Detector | FD | Kalman + RTS |\n|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : rows) {
    absl::StrAppendFormat(&out, "| %g m | %d | %d | %d | %d | %.3f | %.3f | %.3f | %.3f | %.3f |\n",
                          r.threshold_m, r.target_frames, r.matched_frames, r.complete_windows,
                          r.windows, r.pretrained_mps, r.finetuned_mps, r.detector_mps, r.fd_mps,
                          r.kalman_rts_mps);
  }
  return out;
}

Json TransferJson(const std::vector<TransferRow>& rows) {
  Json out = Json::array();
  for (const TransferRow& r : rows) {
    // No windows scored at this threshold: the errors are undefined, null on purpose.
    auto error = [&](double v) { return r.windows == 0 ? FiniteOrNull(v) : Json(v); };
    out.push_back({{"threshold_m", r.threshold_m},
                   {"target_frames", r.target_frames},
                   {"matched_frames", r.matched_frames},
                   {"windows", r.windows},
                   {"pretrained_mps", error(r.pretrained_mps)},
                   {"finetuned_mps", error(r.finetuned_mps)},
                   {"detector_mps", error(r.detector_mps)},
                   {"fd_mps", error(r.fd_mps)},
                   {"kalman_rts_mps", error(r.kalman_rts_mps)}});
  }
  return out;
}

}  // namespace bevel::experiments
