// Writes the synthetic detector's tracking results file for a dataroot (its own track ids, with
// identity switches; datasets/synthetic/synthetic_detector.h), to try refine_tracks on.
//   bazel run //tools:synthetic_tracks -- --dataroot=data/synthetic
//       --version=v1.0-synthetic-mini --out=/tmp/tracks.json
#include <cstdio>
#include <string>

#include "absl/flags/flag.h"
#include "base/cli.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "datasets/synthetic/synthetic_detector.h"
#include "experiments/grade_replay.h"

ABSL_FLAG(std::string, dataroot, "data/synthetic", "The dataroot.");
ABSL_FLAG(std::string, version, "v1.0-synthetic-mini", "The version under --dataroot.");
ABSL_FLAG(std::string, out, "", "The tracking results file to write (required).");
ABSL_FLAG(std::string, config, "",
          "Optional SyntheticDetectorConfig text proto (defaults: synthetic.proto).");
ABSL_FLAG(std::string, grade, "",
          "A detector grade: lidar, camera (SyntheticDetectorConfig.grade, under --config's "
          "fields) or paper (SPEC section 7's noise on the annotations, FD velocity; "
          "experiments/paper_grade.h).");
ABSL_FLAG(bool, detections, false,
          "Write the detection results file (with attributes) instead of the tracking file.");

namespace {

absl::Status Run() {
  if (absl::GetFlag(FLAGS_out).empty()) return absl::InvalidArgumentError("--out is required");
  bevel::synthetic::SyntheticDetectorConfig config;
  if (!absl::GetFlag(FLAGS_config).empty()) {
    BEVEL_RETURN_IF_ERROR(
        bevel::LoadTextProto(bevel::ResolveUserPath(absl::GetFlag(FLAGS_config)), &config));
  }
  BEVEL_ASSIGN_OR_RETURN(const auto nusc, bevel::nuscenes::NuScenes::Load(
                                              bevel::ResolveUserPath(absl::GetFlag(FLAGS_dataroot)),
                                              absl::GetFlag(FLAGS_version)));
  const std::string grade = absl::GetFlag(FLAGS_grade);
  if (grade == "paper" && absl::GetFlag(FLAGS_detections)) {
    return absl::InvalidArgumentError("--grade=paper writes a tracking file only");
  }
  if (!grade.empty() && grade != "paper") config.set_grade(grade);
  BEVEL_RETURN_IF_ERROR(bevel::synthetic::ResolveDetectorConfig(&config));
  BEVEL_ASSIGN_OR_RETURN(
      const bevel::nuscenes::Results tracks,
      absl::GetFlag(FLAGS_detections)
          ? bevel::synthetic::SyntheticDetections(*nusc, config)
          : bevel::experiments::GradeTracks(*nusc, grade == "paper" ? grade : "", config));
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  BEVEL_RETURN_IF_ERROR(bevel::nuscenes::WriteResults(out, tracks));
  std::printf("wrote %zu %s boxes in %zu samples to %s\n", tracks.num_boxes(),
              absl::GetFlag(FLAGS_detections) ? "detected" : "tracked", tracks.samples.size(),
              out.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Writes the synthetic detector's tracking results file.\n"
                     "Usage: synthetic_tracks --dataroot=D --version=V --out=FILE");
  return bevel::ExitWith(Run());
}
