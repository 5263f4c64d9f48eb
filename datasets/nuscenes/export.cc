#include "datasets/nuscenes/export.h"

#include <algorithm>
#include <charconv>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/npy.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/sweeps.h"

namespace bevel::nuscenes {
namespace {

// Shortest text that reads back as the same double; NaN as `nan` (what float('nan') parses).
void AppendDouble(std::string* out, double v) {
  char buf[32];
  const auto result = std::to_chars(buf, buf + sizeof(buf), v);
  out->append(buf, result.ptr);
}

}  // namespace

std::vector<int32_t> FirstKeyframes(const NuScenes& nusc, int n) {
  std::vector<int32_t> samples(nusc.samples().size());
  for (size_t i = 0; i < samples.size(); ++i) samples[i] = static_cast<int32_t>(i);
  auto key = [&](int32_t s) {
    return std::make_pair(nusc.scenes()[nusc.samples()[s].scene].name,
                          nusc.samples()[s].timestamp_us);
  };
  std::stable_sort(samples.begin(), samples.end(),
                   [&](int32_t a, int32_t b) { return key(a) < key(b); });
  if (n >= 0 && static_cast<size_t>(n) < samples.size()) samples.resize(n);
  return samples;
}

namespace {

// Writes every file into `out_dir`, which the caller puts in place.
absl::StatusOr<ExportSummary> WriteExport(const NuScenes& nusc, const ExportOptions& options,
                                          const std::string& out_dir,
                                          const std::function<void(int, int)>& progress) {
  BEVEL_RETURN_IF_ERROR(MakeDirectories(absl::StrCat(out_dir, "/multisweep")));
  ExportSummary summary;

  std::string csv = "token,vx,vy,vz\n";
  csv.reserve(nusc.sample_annotations().size() * 80);
  for (size_t a = 0; a < nusc.sample_annotations().size(); ++a) {
    const Eigen::Vector3d v = BoxVelocity(nusc, static_cast<int32_t>(a));
    csv += nusc.sample_annotations()[a].token.ToString();
    for (int k = 0; k < 3; ++k) {
      csv.push_back(',');
      AppendDouble(&csv, v[k]);
    }
    csv.push_back('\n');
    summary.nan_velocities += !v.allFinite();
  }
  summary.annotations = static_cast<int64_t>(nusc.sample_annotations().size());
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(absl::StrCat(out_dir, "/velocities.csv"), csv));

  const std::vector<int32_t> samples = FirstKeyframes(nusc, options.samples);
  std::string visibility = "annotation_token,camera,visible\n";
  SweepOptions sweep_options;
  sweep_options.nsweeps = options.nsweeps;
  for (size_t i = 0; i < samples.size(); ++i) {
    const int32_t sample = samples[i];
    const std::string token = nusc.samples()[sample].token.ToString();
    BEVEL_ASSIGN_OR_RETURN(PointCloud cloud, AccumulateSweeps(nusc, sample, sweep_options));
    const int64_t P = static_cast<int64_t>(cloud.size());
    // The devkit's (4, P) layout: one row per column, so transpose the interleaved points.
    std::vector<float> rows(4 * P);
    for (int64_t p = 0; p < P; ++p) {
      for (int c = 0; c < 4; ++c) rows[c * P + p] = cloud.xyzi[4 * p + c];
    }
    BEVEL_RETURN_IF_ERROR(
        WriteNpyFloat32(absl::StrCat(out_dir, "/multisweep/", token, ".npy"), rows, {4, P}));
    BEVEL_RETURN_IF_ERROR(WriteNpyFloat32(
        absl::StrCat(out_dir, "/multisweep/", token, "_times.npy"), cloud.time_lag_s, {1, P}));
    summary.points += P;
    for (int32_t a : nusc.SampleAnnotations(sample)) {
      const std::string ann = nusc.sample_annotations()[a].token.ToString();
      for (const char* camera : kCameraChannels) {
        absl::StrAppend(&visibility, ann, ",", camera, ",",
                        VisibleInCamera(nusc, a, camera) ? "1" : "0", "\n");
        ++summary.visibility_rows;
      }
    }
    ++summary.samples;
    if (progress) progress(static_cast<int>(i + 1), static_cast<int>(samples.size()));
  }
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(absl::StrCat(out_dir, "/visibility.csv"), visibility));
  return summary;
}

}  // namespace

absl::StatusOr<ExportSummary> ExportForPython(const NuScenes& nusc, const ExportOptions& options,
                                              const std::string& out_dir,
                                              const std::function<void(int, int)>& progress) {
  if (options.nsweeps < 1) {
    return absl::InvalidArgumentError(absl::StrCat("nsweeps: ", options.nsweeps, " < 1"));
  }
  // The directory is replaced whole: refuse one that holds anything but an earlier export.
  if (FileExists(out_dir) && !FileExists(absl::StrCat(out_dir, "/velocities.csv"))) {
    std::error_code error;
    if (!std::filesystem::is_empty(out_dir, error)) {
      return absl::FailedPreconditionError(
          absl::StrCat(out_dir,
                       " exists and is not an earlier export (no velocities.csv); "
                       "choose a new or empty directory"));
    }
  }
  BEVEL_RETURN_IF_ERROR(RemoveStaleTemporaries(out_dir).status());
  // All or nothing: written into a staging sibling that replaces out_dir only when complete.
  BEVEL_ASSIGN_OR_RETURN(const std::string staged, MakeStagingDirectory(out_dir));
  absl::StatusOr<ExportSummary> summary = WriteExport(nusc, options, staged, progress);
  if (summary.ok()) {
    absl::Status placed = ReplaceDirectory(staged, out_dir);
    if (placed.ok()) return summary;
    summary = placed;
  }
  RemoveTree(staged).IgnoreError();
  return summary;
}

}  // namespace bevel::nuscenes
