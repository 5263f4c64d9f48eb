// Replays a nuScenes tracking results file through the online refiner (learning/refiner):
// every scene's LiDAR sweeps in time order and, at each keyframe, the file's boxes as a
// tracker's tracks; writes the same file with the velocity of every box the refiner could
// refine replaced, and a summary of how many boxes were refined and why the others fell back.
// It reads no annotation: sample_annotation.json and instance.json may be absent.
//   bazel run //tools:refine_tracks -- --dataroot=D --version=V --tracking=FILE
//       --checkpoint=runs/demo/checkpoint.pt --out=FILE
// With --offline, whole tracks instead (auto-labelling: experiments/offline_refine.h): every box
// from its track's past and future, by an offline checkpoint, scene by scene, then the
// static/dynamic split of whole tracks.
#include <cstdio>
#include <set>
#include <string>
#include <vector>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/json.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "estimation/static_tracks.h"
#include "experiments/offline_refine.h"
#include "experiments/track_replay.h"

ABSL_FLAG(std::string, dataroot, "", "The dataroot (required).");
ABSL_FLAG(std::string, version, "v1.0-trainval", "The version under --dataroot.");
ABSL_FLAG(std::string, tracking, "", "The tracking results file to refine (required).");
ABSL_FLAG(std::string, checkpoint, "",
          "A bevel checkpoint, e.g. runs/demo/checkpoint.pt, or one per class, comma-separated: "
          "each refines the classes it was trained on.");
ABSL_FLAG(std::string, out, "", "The refined tracking results file to write (required).");
ABSL_FLAG(std::string, summary, "",
          "Where the summary JSON goes; default: --out with .json replaced by .summary.json.");
ABSL_FLAG(std::string, tracking_names, "",
          "Comma-separated tracking classes to refine with a single checkpoint; default: the "
          "classes it was trained on. The others are written unchanged.");
ABSL_FLAG(int32_t, threads, 2, "Threads for the crops (the output does not depend on it).");
ABSL_FLAG(bool, offline, false,
          "Whole-track mode: every box refined from its track's boxes before and after it, by "
          "an offline checkpoint (trained on windows with future frames), scene by scene.");
ABSL_FLAG(std::string, scenes, "", "Comma-separated scene names to refine; default: every one.");
ABSL_FLAG(bool, static_split, true,
          "With --offline: tracks whose whole trajectory stays put get velocity 0 and the "
          "standing attribute, the others the moving one (estimation/static_tracks.h).");
ABSL_FLAG(double, static_max_displacement_m, 1.0,
          "With --offline: a static track's first and last boxes' mean centres lie closer.");
ABSL_FLAG(double, static_max_spread_m, 1.5,
          "With --offline: a static track's every centre lies closer to its median centre.");
ABSL_FLAG(int32_t, static_min_boxes, 4, "With --offline: shorter tracks are not split.");

namespace {

// Writes the refined file and its summary, both or neither: a failure to write either leaves
// the earlier pair as it was.
absl::Status WriteBoth(const bevel::nuscenes::Results& refined, bevel::Json summary,
                       const std::string& tracking_source, const std::string& out,
                       const std::string& summary_path) {
  const absl::StatusOr<std::string> refined_text = bevel::nuscenes::ResultsToJson(refined);
  if (!refined_text.ok()) {
    return absl::Status(refined_text.status().code(),
                        absl::StrCat(out, ": ", refined_text.status().message()));
  }
  summary["tracking"] = tracking_source;
  summary["out"] = out;
  BEVEL_ASSIGN_OR_RETURN(const std::string text, bevel::DumpJson(summary, 2));
  return bevel::WriteFilesAtomically({{out, *refined_text}, {summary_path, text + "\n"}});
}

absl::Status RunOffline(const bevel::nuscenes::NuScenes& nusc,
                        const bevel::nuscenes::Results& tracking, const std::string& checkpoint,
                        const std::set<std::string>& scenes, const std::string& out,
                        const std::string& summary_path) {
  bevel::experiments::OfflineOptions options;
  options.tracking_names =
      absl::StrSplit(absl::GetFlag(FLAGS_tracking_names), ',', absl::SkipEmpty());
  options.scenes = scenes;
  options.threads = absl::GetFlag(FLAGS_threads);
  options.set_torch_threads = true;
  options.static_split = absl::GetFlag(FLAGS_static_split);
  options.static_tracks.max_displacement_m = absl::GetFlag(FLAGS_static_max_displacement_m);
  options.static_tracks.max_spread_m = absl::GetFlag(FLAGS_static_max_spread_m);
  options.static_tracks.min_boxes = absl::GetFlag(FLAGS_static_min_boxes);
  if (!(options.static_tracks.max_displacement_m > 0) ||
      !(options.static_tracks.max_spread_m > 0) || options.static_tracks.min_boxes < 2) {
    return absl::InvalidArgumentError(
        "--static_max_displacement_m and --static_max_spread_m must be positive and "
        "--static_min_boxes at least 2");
  }
  options.progress = [](size_t done, size_t total) {
    std::fprintf(stderr, "refine_tracks --offline: scene %zu of %zu\n", done, total);
  };
  std::fprintf(stderr, "refine_tracks --offline: %zu boxes in %zu samples, %zu scenes\n",
               tracking.num_boxes(), tracking.samples.size(), nusc.scenes().size());
  bevel::experiments::OfflineSummary summary;
  BEVEL_ASSIGN_OR_RETURN(
      const bevel::nuscenes::Results refined,
      bevel::experiments::RefineTracksOffline(nusc, tracking, checkpoint, options, &summary));
  BEVEL_RETURN_IF_ERROR(WriteBoth(refined, summary.ToJson(), tracking.source, out, summary_path));
  std::printf("%s", summary.ToText().c_str());
  std::printf("wrote %s and %s\n", out.c_str(), summary_path.c_str());
  return absl::OkStatus();
}

absl::Status Run() {
  for (const char* flag : {"dataroot", "tracking", "checkpoint", "out"}) {
    const std::string value = flag == std::string("dataroot")     ? absl::GetFlag(FLAGS_dataroot)
                              : flag == std::string("tracking")   ? absl::GetFlag(FLAGS_tracking)
                              : flag == std::string("checkpoint") ? absl::GetFlag(FLAGS_checkpoint)
                                                                  : absl::GetFlag(FLAGS_out);
    if (value.empty()) return absl::InvalidArgumentError(absl::StrCat("--", flag, " is required"));
  }
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  std::string summary_path = bevel::ResolveUserPath(absl::GetFlag(FLAGS_summary));
  if (summary_path.empty()) {
    summary_path = absl::StrCat(out.size() > 5 && out.substr(out.size() - 5) == ".json"
                                    ? out.substr(0, out.size() - 5)
                                    : out,
                                ".summary.json");
  }
  const std::string tracking_path = bevel::ResolveUserPath(absl::GetFlag(FLAGS_tracking));
  BEVEL_RETURN_IF_ERROR(bevel::CheckDistinctPaths(
      {{"--tracking", tracking_path}, {"--out", out}, {"--summary", summary_path}}));
  bevel::nuscenes::LoadOptions load;
  load.annotations = false;  // provably no ground truth
  BEVEL_ASSIGN_OR_RETURN(const auto nusc, bevel::nuscenes::NuScenes::Load(
                                              bevel::ResolveUserPath(absl::GetFlag(FLAGS_dataroot)),
                                              absl::GetFlag(FLAGS_version), load));
  BEVEL_ASSIGN_OR_RETURN(const bevel::nuscenes::Results tracking,
                         bevel::nuscenes::ReadCheckedResults(tracking_path, *nusc));
  std::vector<std::string> checkpoints =
      absl::StrSplit(absl::GetFlag(FLAGS_checkpoint), ',', absl::SkipEmpty());
  for (std::string& c : checkpoints) c = bevel::ResolveUserPath(c);
  const std::vector<std::string> scene_list =
      absl::StrSplit(absl::GetFlag(FLAGS_scenes), ',', absl::SkipEmpty());
  const std::set<std::string> scenes(scene_list.begin(), scene_list.end());
  for (const std::string& scene : scenes) {
    if (nusc->FindSceneByName(scene) == bevel::nuscenes::kNone) {
      return absl::NotFoundError(
          absl::StrCat("--scenes: no scene \"", scene, "\" in ", absl::GetFlag(FLAGS_version)));
    }
  }
  const bevel::estimation::StaticTrackConfig split_defaults;
  if (!absl::GetFlag(FLAGS_offline) &&
      (!absl::GetFlag(FLAGS_static_split) ||
       absl::GetFlag(FLAGS_static_max_displacement_m) != split_defaults.max_displacement_m ||
       absl::GetFlag(FLAGS_static_max_spread_m) != split_defaults.max_spread_m ||
       absl::GetFlag(FLAGS_static_min_boxes) != split_defaults.min_boxes)) {
    return absl::InvalidArgumentError(
        "--static_split and --static_* split whole tracks: they need --offline");
  }
  if (absl::GetFlag(FLAGS_offline)) {
    if (checkpoints.size() != 1) {
      return absl::InvalidArgumentError("--offline takes one --checkpoint");
    }
    return RunOffline(*nusc, tracking, checkpoints.front(), scenes, out, summary_path);
  }
  bevel::experiments::ReplayOptions options;
  options.scenes = scenes;
  options.tracking_names =
      absl::StrSplit(absl::GetFlag(FLAGS_tracking_names), ',', absl::SkipEmpty());
  options.refiner.num_threads = absl::GetFlag(FLAGS_threads);
  options.refiner.set_torch_threads = true;
  std::fprintf(stderr, "refine_tracks: %zu boxes in %zu samples, %zu scenes; %zu checkpoint(s)\n",
               tracking.num_boxes(), tracking.samples.size(), nusc->scenes().size(),
               checkpoints.size());
  options.progress = [](size_t done, size_t total) {
    std::fprintf(stderr, "refine_tracks: scene %zu of %zu\n", done, total);
  };
  std::vector<bevel::experiments::ReplaySummary> summaries;
  BEVEL_ASSIGN_OR_RETURN(const bevel::nuscenes::Results refined,
                         bevel::experiments::RefineTrackingPerClass(*nusc, tracking, checkpoints,
                                                                    options, &summaries));
  // One checkpoint: its summary as before; several: one per checkpoint, in order.
  bevel::Json json = summaries.front().ToJson();
  if (summaries.size() > 1) {
    json = bevel::Json::object();
    json["per_checkpoint"] = bevel::Json::array();
    for (const auto& s : summaries) json["per_checkpoint"].push_back(s.ToJson());
  }
  BEVEL_RETURN_IF_ERROR(WriteBoth(refined, json, tracking.source, out, summary_path));
  for (const auto& s : summaries) std::printf("%s", s.ToText().c_str());
  std::printf("wrote %s and %s\n", out.c_str(), summary_path.c_str());
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Refines the velocities of a nuScenes tracking results file with bevel's "
                     "online refiner, reading no annotation.\n"
                     "Usage: refine_tracks --dataroot=D --version=V --tracking=FILE "
                     "--checkpoint=FILE --out=FILE [--offline]");
  return bevel::ExitWith(Run());
}
