// The nuScenes detection metrics of a detection or tracking results file, as the devkit's
// DetectionEval computes them (datasets/nuscenes/detection_eval.h): AP, ATE, ASE, AOE, AVE, AAE
// per class, their means and NDS. Writes DIR/metrics_summary.json (the devkit's keys and
// layout), DIR/metrics_table.md, DIR/<class>_curves.png (precision-recall and TP-error curves, as
// the devkit plots them) and DIR/config.txt (what made them), all or nothing.
//   bazel run //tools:nuscenes_eval -- --results=FILE --dataroot=D --version=V --split=NAME
//       --out=DIR [--eval_config=detection_cvpr_2019]
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/plot.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/detection_eval.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"

ABSL_FLAG(std::string, results, "", "Detection or tracking results file (required).");
ABSL_FLAG(std::string, dataroot, "", "The nuScenes dataroot (required).");
ABSL_FLAG(std::string, version, "v1.0-trainval", "The version under --dataroot.");
ABSL_FLAG(std::string, split, "val",
          "The split to score: a split of the dataroot's own <version>/splits.textproto, else "
          "an official one (train, val, test, mini_train, mini_val). The results must hold "
          "exactly its samples.");
ABSL_FLAG(std::string, out, "", "Output directory (required); replaced whole on success.");
ABSL_FLAG(bool, only_split_samples, false,
          "Score only the results' samples of --split, dropping the others (the devkit refuses a "
          "file with samples outside the split; this says how many it dropped).");
ABSL_FLAG(std::string, eval_config, "detection_cvpr_2019", "The devkit's eval config name.");

namespace {

namespace nu = bevel::nuscenes;

constexpr const char* kOutputs[] = {"metrics_summary.json", "metrics_table.md", "config.txt"};
constexpr char kCurvesSuffix[] = "_curves.png";

// The devkit's class plots, one PNG per class with annotations: precision against recall at
// each threshold, and the five TP errors against recall at the TP threshold.
absl::Status WriteCurves(const nu::DetectionMetrics& metrics, const nu::DetectionEvalConfig& config,
                         const std::string& dir) {
  for (const nu::ClassDetectionMetrics& c : metrics.classes) {
    if (c.num_gt == 0) continue;
    bevel::Figure fig(1300, 520, 2, 1);
    fig.title =
        absl::StrCat(c.name, ": ", c.num_gt, " annotations, ", c.num_predictions, " predictions");
    bevel::Panel& pr = fig.panel(0);
    pr.title = "precision - recall";
    pr.x_label = "recall";
    pr.y_label = "precision";
    pr.x_min = pr.y_min = 0;
    pr.x_max = pr.y_max = 1;
    std::vector<double> recall(101);
    for (int k = 0; k < 101; ++k) recall[k] = k / 100.0;
    for (size_t t = 0; t < config.dist_ths_m.size(); ++t) {
      bevel::Series series;
      series.name = absl::StrFormat("%.1f m: AP %.3f", config.dist_ths_m[t], c.ap[t]);
      series.x = recall;
      series.y = c.precision_curves[t];
      pr.series.push_back(std::move(series));
    }
    bevel::Panel& tp = fig.panel(1);
    tp.title = absl::StrFormat("TP errors at %.1f m", config.dist_th_tp_m);
    tp.x_label = "recall";
    tp.y_label = "error (m, 1-IoU, rad, m/s, 1-acc)";
    tp.x_min = 0;
    tp.x_max = 1;
    tp.y_min = 0;
    const int first = static_cast<int>(std::nearbyint(100 * config.min_recall)) + 1;
    for (int m = 0; m < nu::kNumTpMetrics; ++m) {
      if (std::isnan(c.tp_errors[m]) || c.max_recall_index < first) continue;
      bevel::Series series;
      series.name = absl::StrFormat("%s %.3f", nu::kTpMetricShortNames[m], c.tp_errors[m]);
      for (int k = first; k <= c.max_recall_index; ++k) {
        series.x.push_back(recall[k]);
        series.y.push_back(c.tp_error_curves[m][k]);
      }
      tp.series.push_back(std::move(series));
    }
    BEVEL_RETURN_IF_ERROR(fig.WritePng(absl::StrCat(dir, "/", c.name, kCurvesSuffix)));
  }
  return absl::OkStatus();
}

// The directory is replaced whole: refuse one that holds anything this tool did not write.
absl::Status CheckReplaceable(const std::string& dir) {
  return bevel::CheckOnlyOwnFiles(
      dir,
      [](const std::string& name) {
        bool ours = absl::EndsWith(name, kCurvesSuffix);
        for (const char* o : kOutputs) ours = ours || name == o;
        return ours;
      },
      "nuscenes_eval");
}

absl::Status Run() {
  for (const auto& [flag, value] : {std::pair("results", absl::GetFlag(FLAGS_results)),
                                    std::pair("dataroot", absl::GetFlag(FLAGS_dataroot)),
                                    std::pair("out", absl::GetFlag(FLAGS_out))}) {
    if (value.empty()) return absl::InvalidArgumentError(absl::StrCat("--", flag, " is required"));
  }
  const std::string results_path = bevel::ResolveUserPath(absl::GetFlag(FLAGS_results));
  const std::string dataroot = bevel::ResolveUserPath(absl::GetFlag(FLAGS_dataroot));
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_RETURN_IF_ERROR(CheckReplaceable(out));
  BEVEL_ASSIGN_OR_RETURN(const nu::DetectionEvalConfig config,
                         nu::DetectionEvalConfigNamed(absl::GetFlag(FLAGS_eval_config)));
  std::vector<std::string> warnings;
  BEVEL_ASSIGN_OR_RETURN(nu::Results results, nu::ReadResults(results_path, &warnings));
  std::fprintf(stderr, "nuscenes_eval: %s: %zu samples, %zu boxes (%s); loading %s/%s\n",
               results_path.c_str(), results.samples.size(), results.num_boxes(),
               results.tracking ? "tracking" : "detection", dataroot.c_str(),
               absl::GetFlag(FLAGS_version).c_str());
  BEVEL_ASSIGN_OR_RETURN(auto nusc, nu::NuScenes::Load(dataroot, absl::GetFlag(FLAGS_version)));
  BEVEL_ASSIGN_OR_RETURN(const std::vector<std::string> scenes,
                         nu::EvalSplitScenes(*nusc, absl::GetFlag(FLAGS_split)));
  std::string dropped;
  if (absl::GetFlag(FLAGS_only_split_samples)) {
    BEVEL_ASSIGN_OR_RETURN(nu::Results kept, nu::ResultsOfScenes(*nusc, results, scenes));
    dropped = absl::StrCat(" (--only_split_samples: ", results.samples.size() - kept.samples.size(),
                           " samples outside the split dropped, ", kept.samples.size(), " kept)");
    results = std::move(kept);
  }
  BEVEL_ASSIGN_OR_RETURN(const std::vector<std::string> expected,
                         nu::SampleTokensOfScenes(*nusc, scenes));
  const std::vector<std::string> problems = nu::ValidateResults(results, nusc.get(), &expected);
  if (!problems.empty()) {
    const size_t shown = std::min<size_t>(problems.size(), 5);
    return absl::InvalidArgumentError(
        absl::StrCat(problems.size(),
                     " problems in the results (`bazel run //tools:results_check` lists "
                     "them all):\n  ",
                     absl::StrJoin(problems.begin(), problems.begin() + shown, "\n  ")));
  }
  for (const std::string& w : warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  BEVEL_ASSIGN_OR_RETURN(const nu::DetectionMetrics metrics,
                         nu::EvaluateDetections(*nusc, results, scenes, config));
  const std::string table = absl::StrCat(
      "# nuScenes detection metrics\n\n`", results_path, "` on ", dataroot, " ",
      absl::GetFlag(FLAGS_version), " split ", absl::GetFlag(FLAGS_split), " (", scenes.size(),
      " scenes)", dropped, ", ", config.name, "\n\n", nu::MetricsMarkdown(metrics, config));
  const std::string provenance = absl::StrCat(
      "results: ", results_path, "\ndataroot: ", dataroot,
      "\nversion: ", absl::GetFlag(FLAGS_version), "\nsplit: ", absl::GetFlag(FLAGS_split),
      "\nonly_split_samples: ", absl::GetFlag(FLAGS_only_split_samples) ? "true" : "false",
      "\nscenes: ", absl::StrJoin(scenes, " "), "\neval_config: ", config.name, "\n");
  // Staged whole: a failure removes the staging copy and leaves --out as it was.
  BEVEL_ASSIGN_OR_RETURN(bevel::StagedDirectory staged, bevel::StagedDirectory::Begin(out, true));
  BEVEL_RETURN_IF_ERROR(nu::WriteMetricsSummary(staged.path() + "/metrics_summary.json", metrics,
                                                config, results.meta_json));
  BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(staged.path() + "/metrics_table.md", table));
  BEVEL_RETURN_IF_ERROR(bevel::WriteFileAtomically(staged.path() + "/config.txt", provenance));
  BEVEL_RETURN_IF_ERROR(WriteCurves(metrics, config, staged.path()));
  BEVEL_RETURN_IF_ERROR(staged.Commit());
  std::printf(
      "%s\nwrote %s/metrics_summary.json, metrics_table.md, <class>_curves.png, config.txt\n",
      table.c_str(), out.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Scores a nuScenes detection or tracking results file with the devkit's "
                     "detection metrics.\nUsage: nuscenes_eval --results=FILE --dataroot=D "
                     "--version=V --split=NAME --out=DIR [--eval_config=detection_cvpr_2019]");
  return bevel::ExitWith(Run());
}
