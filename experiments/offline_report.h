// Offline windows (WindowConfig.num_future_frames > 0) scored against themselves cut at their
// target (issue 32): for each method, its offline estimate and its online one
// (estimation::kOnlineSuffix, the same boxes up to the target), the paired difference with 95 %
// intervals over instances and over scenes, and the relative change of the mean.
//
//   BEVEL_ASSIGN_OR_RETURN(const std::string md,
//                          WriteOfflineReport(results, methods, options, 7, 3, run_dir));
#ifndef BEVEL_EXPERIMENTS_OFFLINE_REPORT_H_
#define BEVEL_EXPERIMENTS_OFFLINE_REPORT_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "estimation/evaluation.h"

namespace bevel::experiments {

struct OfflineRow {
  std::string method;
  double offline_mean_mps = 0, online_mean_mps = 0;
  estimation::PairedDifference paired;  // offline minus online
  double relative_change() const { return paired.mean_mps / online_mean_mps; }
};

// One row per method of `methods` whose online twin every result holds (the others, the twins
// themselves included, are skipped).
std::vector<OfflineRow> OfflineRows(const std::vector<estimation::WindowResult>& results,
                                    const std::vector<std::string>& methods,
                                    const estimation::EvaluateOptions& options);

// The rows as a markdown table with its heading.
std::string OfflineMarkdown(const std::vector<OfflineRow>& rows, int past, int future);

// The rows of `methods` (OfflineRows) written to <dir>/offline.md for windows of `num_frames`
// keyframes, `num_future_frames` of them after the target; returns the markdown.
absl::StatusOr<std::string> WriteOfflineReport(const std::vector<estimation::WindowResult>& results,
                                               const std::vector<std::string>& methods,
                                               const estimation::EvaluateOptions& options,
                                               int num_frames, int num_future_frames,
                                               const std::string& dir);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_OFFLINE_REPORT_H_
