#include "experiments/baseline_tuning.h"

#include <cstdio>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/parallel.h"
#include "base/status_macros.h"
#include "estimation/estimators.h"
#include "estimation/evaluation.h"
#include "estimation/lidar_fusion.h"
#include "estimation/target_points.h"
#include "experiments/pipeline.h"

namespace bevel::experiments {
namespace {

// Mean and median of ||estimate(i) - label_i|| over the windows.
template <typename Estimate>
estimation::ErrorStats ErrorsOf(const std::vector<estimation::WindowTracks>& windows, int threads,
                                Estimate&& estimate) {
  std::vector<double> errors(windows.size());
  ParallelFor(windows.size(), threads,
              [&](size_t i) { errors[i] = (estimate(i) - windows[i].label).norm(); });
  return estimation::Stats(std::move(errors));
}

}  // namespace

absl::StatusOr<BaselineTuning> TuneBaselines(
    const nuscenes::NuScenes& nusc, const std::vector<estimation::WindowTracks>& windows,
    const ExperimentConfig& config, const TuningGrid& grid, const std::string& split,
    const std::function<void(const std::string&)>& progress) {
  if (windows.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("no windows in split '", split, "' to tune on"));
  }
  auto say = [&](const std::string& line) {
    if (progress) progress(line);
  };
  const int threads = Threads(config);
  BaselineTuning out;
  out.split = split;
  out.windows = static_cast<int>(windows.size());

  for (double sigma_a : grid.kalman_sigma_a_mps2) {
    estimation::EstimatorConfig e = config.estimators();
    e.set_sigma_a_mps2(sigma_a);
    const estimation::ErrorStats s = ErrorsOf(windows, threads, [&](size_t i) {
      return Eigen::Vector2d(
          estimation::KalmanRtsStates(e, windows[i].input)[estimation::TargetOf(windows[i])]
              .tail<2>());
    });
    out.kalman.push_back({sigma_a, 0, 0, s.mean, s.median, 0});
  }
  out.spec_sigma_a_mps2 = config.estimators().sigma_a_mps2();
  out.spec_kalman_mean_mps =
      ErrorsOf(windows, threads, [&](size_t i) {
        return Eigen::Vector2d(
            estimation::KalmanRtsStates(config.estimators(),
                                        windows[i].input)[estimation::TargetOf(windows[i])]
                .tail<2>());
      }).mean;

  say(absl::StrFormat("every classical method at the config's knobs on %d %s windows",
                      windows.size(), split));
  BEVEL_ASSIGN_OR_RETURN(const auto results, EvaluateBaselines(nusc, windows, config));
  for (const std::string& name : BaselineNames(config)) {
    std::vector<double> errors;
    for (const estimation::WindowResult& r : results) {
      errors.push_back((r.estimates.at(name) - r.label).norm());
    }
    out.at_config.emplace_back(name, estimation::Stats(std::move(errors)));
  }

  say(absl::StrFormat("lidar_fused's measurements on %d %s windows (the registrations)",
                      windows.size(), split));
  const estimation::TargetPointSource points(nusc, config.lidar(),
                                             config.windows().reference_channel());
  std::vector<estimation::FusedParts> parts(windows.size());
  std::vector<absl::Status> status(windows.size());
  ParallelFor(windows.size(), threads, [&](size_t i) {
    auto target = points.Gather(*windows[i].window, windows[i].input);  // the input boxes alone
    if (!target.ok()) {
      status[i] = target.status();
      return;
    }
    parts[i] = estimation::ComputeFusedParts(config.lidar(), config.estimators(), windows[i].input,
                                             *target);
  });
  for (const absl::Status& s : status) BEVEL_RETURN_IF_ERROR(s);

  say(absl::StrFormat("lidar_fused over %d grid points", grid.fused_sigma_a_mps2.size() *
                                                             grid.fused_flow_std_mps.size() *
                                                             grid.fused_gate_sigma.size()));
  for (double sigma_a : grid.fused_sigma_a_mps2) {
    for (double flow_std : grid.fused_flow_std_mps) {
      for (double gate : grid.fused_gate_sigma) {
        estimation::LidarEstimatorConfig c = config.lidar();
        c.set_fused_sigma_a_mps2(sigma_a);
        c.set_fused_flow_std_mps(flow_std);
        c.set_fused_gate_sigma(gate);
        const estimation::ErrorStats free = ErrorsOf(windows, threads, [&](size_t i) {
          return FuseParts(c, parts[i], false, estimation::TargetOf(windows[i])).velocity;
        });
        const estimation::ErrorStats along = ErrorsOf(windows, threads, [&](size_t i) {
          return FuseParts(c, parts[i], true, estimation::TargetOf(windows[i])).velocity;
        });
        out.fused.push_back({sigma_a, flow_std, gate, free.mean, free.median, along.mean});
      }
    }
  }
  auto best = [](const std::vector<TuningRow>& rows) {
    size_t b = 0;
    for (size_t i = 1; i < rows.size(); ++i) {
      if (rows[i].mean_mps < rows[b].mean_mps) b = i;
    }
    return b;
  };
  if (out.fused.empty() || out.kalman.empty()) {
    return absl::InvalidArgumentError("the tuning grid has an empty axis");
  }
  out.best_fused = best(out.fused);
  out.best_kalman = best(out.kalman);
  return out;
}

std::string TuningMarkdown(const BaselineTuning& t) {
  const TuningRow& f = t.fused[t.best_fused];
  const TuningRow& k = t.kalman[t.best_kalman];
  std::string md = absl::StrFormat(
      "# The classical rivals tuned on %s\n\n%d windows of the %s split, under the config's box "
      "noise; the test split is not read. Score: mean vector error ||v_hat - v_gt||, m/s.\n\n"
      "| Method | Knobs | Mean | Median |\n|---|---|---|---|\n"
      "| kalman_rts (SPEC.md section 8) | sigma_a %g | %.3f | |\n"
      "| kalman_rts_tuned | sigma_a %g | %.3f | %.3f |\n"
      "| lidar_fused | sigma_a %g, flow std %g, gate %g | %.3f | %.3f |\n"
      "| lidar_fused_heading | the same | %.3f | |\n\n",
      t.split, t.windows, t.split, t.spec_sigma_a_mps2, t.spec_kalman_mean_mps, k.sigma_a_mps2,
      k.mean_mps, k.median_mps, f.sigma_a_mps2, f.flow_std_mps, f.gate_sigma, f.mean_mps,
      f.median_mps, f.heading_mean_mps);
  absl::StrAppend(&md,
                  "## Every classical method at the config's knobs\n\n| Method | Mean | Median "
                  "|\n|---|---|---|\n");
  for (const auto& [name, s] : t.at_config) {
    absl::StrAppendFormat(&md, "| %s | %.3f | %.3f |\n", name, s.mean, s.median);
  }
  absl::StrAppend(&md,
                  "\n## kalman_rts_tuned: process noise\n\n| sigma_a (m/s^2) | Mean | Median |\n"
                  "|---|---|---|\n");
  for (const TuningRow& r : t.kalman) {
    absl::StrAppendFormat(&md, "| %g | %.3f | %.3f |\n", r.sigma_a_mps2, r.mean_mps, r.median_mps);
  }
  absl::StrAppend(&md,
                  "\n## lidar_fused: every grid point\n\n"
                  "| sigma_a (m/s^2) | flow std (m/s) | gate (sigma) | Mean | Median | "
                  "Heading variant's mean |\n|---|---|---|---|---|---|\n");
  for (size_t i = 0; i < t.fused.size(); ++i) {
    const TuningRow& r = t.fused[i];
    absl::StrAppendFormat(&md, "| %g | %g | %g | %s%.3f%s | %.3f | %.3f |\n", r.sigma_a_mps2,
                          r.flow_std_mps, r.gate_sigma, i == t.best_fused ? "**" : "", r.mean_mps,
                          i == t.best_fused ? "**" : "", r.median_mps, r.heading_mean_mps);
  }
  return md;
}

std::string TunedConfigText(const BaselineTuning& t) {
  const TuningRow& f = t.fused[t.best_fused];
  return absl::StrFormat(
      "# Tuned on %s by experiments:tune_baselines (%d windows).\n"
      "lidar { fused_sigma_a_mps2: %g fused_flow_std_mps: %g fused_gate_sigma: %g }\n"
      "estimators { tuned_sigma_a_mps2: %g }\n",
      t.split, t.windows, f.sigma_a_mps2, f.flow_std_mps, f.gate_sigma,
      t.kalman[t.best_kalman].sigma_a_mps2);
}

}  // namespace bevel::experiments
