#include "experiments/detector_transfer.h"

#include <cstdio>
#include <functional>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "datasets/nuscenes/sweeps.h"
#include "estimation/detector_matching.h"
#include "estimation/estimators.h"
#include "estimation/evaluation.h"
#include "experiments/pipeline.h"
#include "learning/predictor.h"
#include "learning/trainer.h"
#include "tools/base/file.h"
#include "tools/base/status_macros.h"
#include "tools/base/textproto.h"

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
  uint64_t h = 1469598103934665603ull ^ config.split_seed();
  for (char c : instance_token) h = (h ^ static_cast<unsigned char>(c)) * 1099511628211ull;
  return (h >> 11) * 0x1.0p-53 < config.holdout_fraction();
}

}  // namespace

absl::StatusOr<std::vector<TransferRow>> RunTransfer(const nuscenes::NuScenes& nusc,
                                                     const nuscenes::WindowIndex& index,
                                                     const ExperimentConfig& config,
                                                     const std::string& checkpoint,
                                                     const nuscenes::Results& results,
                                                     const std::string& out_dir) {
  const TransferConfig& tc = config.transfer();  // resolved by LoadExperimentConfig
  BEVEL_ASSIGN_OR_RETURN(auto predictor, learning::Predictor::Load(checkpoint));
  const auto eval_windows = WindowsOf(index, FinalSplit(config));
  std::vector<TransferRow> rows;
  nuscenes::Results refined = results;
  for (int t = 0; t < tc.thresholds_m_size(); ++t) {
    estimation::MatchConfig match;
    match.detection_class = tc.detection_class();
    match.min_score = tc.min_score();
    match.threshold_m = tc.thresholds_m(t);
    estimation::MatchSummary summary;
    BEVEL_ASSIGN_OR_RETURN(
        auto matched, estimation::MatchWindows(nusc, eval_windows, results, match,
                                               config.windows().reference_channel(), &summary));
    TransferRow row;
    row.threshold_m = match.threshold_m;
    row.target_frames = summary.target_frames;
    row.matched_frames = summary.matched_frames;
    row.complete_windows = summary.complete_windows;
    // Split by instance.
    std::vector<const nuscenes::Window*> tune_w, held_w;
    std::vector<estimation::Track> tune_tracks, held_tracks;
    std::vector<const estimation::DetectorWindow*> held_dw, tune_dw;
    for (const auto& dw : matched) {
      if (HeldOut(dw.window->instance_token(), tc)) {
        held_w.push_back(dw.window);
        held_tracks.push_back(dw.boxes);
        held_dw.push_back(&dw);
      } else {
        tune_w.push_back(dw.window);
        tune_tracks.push_back(dw.boxes);
        tune_dw.push_back(&dw);
      }
    }
    std::fprintf(stderr,
                 "  transfer at %.0f m: %lld of %lld target frames matched, %lld complete "
                 "windows (%zu to fine-tune on, %zu held out)\n",
                 match.threshold_m, static_cast<long long>(row.matched_frames),
                 static_cast<long long>(row.target_frames),
                 static_cast<long long>(row.complete_windows), tune_w.size(), held_w.size());
    row.windows = static_cast<int64_t>(held_w.size());
    if (held_w.empty() || tune_w.empty()) {
      row.pretrained_mps = row.finetuned_mps = row.detector_mps = row.fd_mps = row.kalman_rts_mps =
          std::nan("");
      rows.push_back(row);
      continue;
    }
    BEVEL_ASSIGN_OR_RETURN(auto held, predictor->BuildDataset(nusc, held_w, Threads(config)));
    BEVEL_ASSIGN_OR_RETURN(auto tune, predictor->BuildDataset(nusc, tune_w, Threads(config)));
    std::vector<Eigen::Vector2d> labels, detector, fd, kalman;
    for (size_t i = 0; i < held_w.size(); ++i) {
      labels.push_back(held->window(i).label);
      detector.push_back(held_dw[i]->detector_velocity);
      fd.push_back(estimation::FiniteDifference(held_tracks[i]));
      kalman.push_back(
          estimation::KalmanRtsStates(config.estimators(), held_tracks[i]).back().tail<2>());
    }
    BEVEL_ASSIGN_OR_RETURN(const auto pretrained, predictor->PredictTracks(*held, held_tracks));
    row.pretrained_mps = MeanError(pretrained, labels);
    row.detector_mps = MeanError(detector, labels);
    row.fd_mps = MeanError(fd, labels);
    row.kalman_rts_mps = MeanError(kalman, labels);

    learning::TrainSetup setup;
    setup.meta = predictor->meta();
    learning::TrainConfig& train = *setup.meta.mutable_train();
    train.set_epochs(tc.finetune_epochs());
    train.set_learning_rate(tc.finetune_learning_rate());
    train.clear_freeze();
    train.add_freeze("bev_encoder");
    train.add_freeze("crop_encoder");
    setup.meta.set_run_config(ToTextProto(config));
    setup.init_checkpoint = checkpoint;
    setup.train_tracks = &tune_tracks;
    setup.val_tracks = &held_tracks;
    setup.show_progress = false;
    setup.checkpoint_path =
        absl::StrCat(out_dir, "/transfer_", absl::StrFormat("%g", match.threshold_m), "m.pt");
    BEVEL_RETURN_IF_ERROR(learning::Train(setup, *tune, held.get()).status());
    BEVEL_ASSIGN_OR_RETURN(auto tuned, learning::Predictor::Load(setup.checkpoint_path));
    BEVEL_ASSIGN_OR_RETURN(const auto finetuned, tuned->PredictTracks(*held, held_tracks));
    row.finetuned_mps = MeanError(finetuned, labels);
    rows.push_back(row);

    if (t == 0) {
      // The refined results file: every window's final box gets the fine-tuned velocity.
      auto refine = [&](const learning::WindowDataset& data,
                        const std::vector<estimation::Track>& tracks,
                        const std::vector<const estimation::DetectorWindow*>& dws) -> absl::Status {
        BEVEL_ASSIGN_OR_RETURN(const auto v, tuned->PredictTracks(data, tracks));
        for (size_t i = 0; i < dws.size(); ++i) {
          const auto& [sample, box] = dws[i]->matched.back();
          const int32_t s = nusc.FindSample(*nuscenes::Token::Parse(sample));
          const int32_t sd = nusc.SampleDataOf(s, config.windows().reference_channel());
          const geometry::RigidTransform global_from_ego =
              nuscenes::GlobalFromEgo(nusc, nusc.sample_data()[sd]);
          const Eigen::Vector3d vg =
              global_from_ego.rotation() * Eigen::Vector3d(v[i].x(), v[i].y(), 0.0);
          refined.boxes[sample][box].velocity = {vg.x(), vg.y()};
        }
        return absl::OkStatus();
      };
      BEVEL_RETURN_IF_ERROR(refine(*held, held_tracks, held_dw));
      BEVEL_RETURN_IF_ERROR(refine(*tune, tune_tracks, tune_dw));
    }
  }
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(absl::StrCat(out_dir, "/refined_results.json"),
                                            nuscenes::ResultsToJson(refined)));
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

std::string TransferJson(const std::vector<TransferRow>& rows) {
  auto num = [](double v) { return std::isfinite(v) ? absl::StrFormat("%.6f", v) : "null"; };
  std::string out = "\"transfer\": [";
  for (size_t i = 0; i < rows.size(); ++i) {
    const auto& r = rows[i];
    absl::StrAppend(&out, i ? ", " : "",
                    absl::StrFormat("{\"threshold_m\": %g, \"target_frames\": %d, "
                                    "\"matched_frames\": %d, \"windows\": %d, ",
                                    r.threshold_m, r.target_frames, r.matched_frames, r.windows),
                    "\"pretrained_mps\": ", num(r.pretrained_mps),
                    ", \"finetuned_mps\": ", num(r.finetuned_mps),
                    ", \"detector_mps\": ", num(r.detector_mps), ", \"fd_mps\": ", num(r.fd_mps),
                    ", \"kalman_rts_mps\": ", num(r.kalman_rts_mps), "}");
  }
  return out + "]";
}

}  // namespace bevel::experiments
