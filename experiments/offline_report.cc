#include "experiments/offline_report.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/file.h"
#include "base/status_macros.h"

namespace bevel::experiments {

std::vector<OfflineRow> OfflineRows(const std::vector<estimation::WindowResult>& results,
                                    const std::vector<std::string>& methods,
                                    const estimation::EvaluateOptions& options) {
  std::vector<OfflineRow> rows;
  for (const std::string& method : methods) {
    const std::string online = method + estimation::kOnlineSuffix;
    bool every = !results.empty();
    for (const estimation::WindowResult& r : results) {
      every = every && r.estimates.count(method) && r.estimates.count(online);
    }
    if (!every) continue;
    estimation::EvaluateOptions paired = options;
    paired.classical = {online};
    const estimation::Report report = estimation::Evaluate(results, {method, online}, paired);
    OfflineRow row;
    row.method = method;
    row.offline_mean_mps = report.methods[0].all.mean;
    row.online_mean_mps = report.methods[1].all.mean;
    for (const estimation::PairedDifference& d : report.paired) {
      if (d.method == method) row.paired = d;
    }
    rows.push_back(row);
  }
  return rows;
}

std::string OfflineMarkdown(const std::vector<OfflineRow>& rows, int past, int future) {
  std::string md = absl::StrFormat(
      "## Offline against online: %d past keyframes, the target, %d future\n\n"
      "Each method on the whole window (offline) and on the same boxes cut at the target (online, "
      "`<method>%s`). Paired over the same windows: offline minus online, m/s, with 95 %% "
      "bootstrap intervals over instances and over scenes; below 0, offline is better.\n\n"
      "| method | offline mean | online mean | offline - online | 95 %% interval, instances | "
      "95 %% interval, scenes | change | verdict |\n|---|---|---|---|---|---|---|---|\n",
      past, future, estimation::kOnlineSuffix);
  for (const OfflineRow& r : rows) {
    absl::StrAppend(
        &md,
        absl::StrFormat("| %s | %.4f | %.4f | %+.4f | [%+.4f, %+.4f] | [%+.4f, %+.4f] | "
                        "%+.1f %% | %s |\n",
                        r.method, r.offline_mean_mps, r.online_mean_mps, r.paired.mean_mps,
                        r.paired.ci.lo, r.paired.ci.hi, r.paired.scene_ci.lo, r.paired.scene_ci.hi,
                        100 * r.relative_change(), estimation::ShortVerdict(r.paired)));
  }
  return md;
}

absl::StatusOr<std::string> WriteOfflineReport(const std::vector<estimation::WindowResult>& results,
                                               const std::vector<std::string>& methods,
                                               const estimation::EvaluateOptions& options,
                                               int num_frames, int num_future_frames,
                                               const std::string& dir) {
  const std::string md = OfflineMarkdown(OfflineRows(results, methods, options),
                                         num_frames - 1 - num_future_frames, num_future_frames);
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(absl::StrCat(dir, "/offline.md"), md));
  return md;
}

}  // namespace bevel::experiments
