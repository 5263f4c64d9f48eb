#include "experiments/offline_refine.h"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/time/clock.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/sweeps.h"
#include "estimation/tracker_windows.h"
#include "learning/learning_config.h"
#include "learning/predictor.h"

namespace bevel::experiments {
namespace {

// The process's resident memory now and at its peak, MB (Linux).
double ResidentMb() {
  std::ifstream statm("/proc/self/statm");
  long pages = 0, resident = 0;
  if (!(statm >> pages >> resident)) return 0;
  return static_cast<double>(resident) * static_cast<double>(sysconf(_SC_PAGESIZE)) / 1e6;
}
double PeakResidentMb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) * 1024 / 1e6;  // KiB
}

// A target keyframe's boxes of one class by tracking id (BuildTrackerWindows has refused an id
// given twice), and the planar rotation from its reference ego frame, the windows' frame, into
// the global frame.
struct TargetSample {
  std::map<std::string, size_t> box_of_id;
  Eigen::Matrix2d global_from_ego;
};

TargetSample TargetSampleOf(const nuscenes::NuScenes& nusc, const std::string& token,
                            const std::vector<nuscenes::ResultBox>& boxes, const std::string& name,
                            const std::string& channel) {
  TargetSample out;
  for (size_t b = 0; b < boxes.size(); ++b) {
    if (boxes[b].name == name) out.box_of_id.emplace(boxes[b].tracking_id, b);
  }
  // The windows' samples are the dataroot's and have the channel (BuildDataset checked both).
  const int32_t sample = nusc.FindSample(nuscenes::Token::FromStringOrDie(token));
  out.global_from_ego =
      nuscenes::GlobalFromEgo(nusc, nusc.sample_data()[nusc.SampleDataOf(sample, channel)])
          .rotation()
          .topLeftCorner<2, 2>();
  return out;
}

struct Refining {
  const nuscenes::NuScenes& nusc;
  const learning::Predictor& predictor;
  const OfflineOptions& options;
  const std::vector<std::string>& names;
  const nuscenes::Results& tracking;  // the file as read: the windows' input
  nuscenes::Results* out;
  OfflineSummary* summary;
};

// One class's windows of one scene through the model, written into r.out; what it cost added to
// `cost` (the memory while the scene's keyframes are held).
absl::Status RefineClassInScene(const Refining& r, const std::string& scene,
                                const std::string& name, SceneCost* cost) {
  const learning::InputConfig& input = r.predictor.meta().input();
  estimation::TrackerWindowConfig config;
  config.label = false;  // no annotation is read
  config.tracking_name = name;
  config.num_frames = input.num_frames();
  config.num_future_frames = input.num_future_frames();
  config.min_frames = learning::MinFrames(input);
  config.max_abs_xy_m = 0.5 * input.bev().extent_m();
  config.reference_channel = input.reference_channel();
  BEVEL_ASSIGN_OR_RETURN(
      const estimation::TrackerWindows w,
      estimation::BuildTrackerWindows(r.nusc, r.tracking, {scene}, "offline", config));
  r.summary->outcomes["short_history"] += w.summary.short_history;
  r.summary->outcomes["out_of_range"] += w.summary.out_of_range;
  cost->boxes += w.summary.boxes;
  cost->windows += static_cast<int64_t>(w.tracks.size());
  if (w.tracks.empty()) return absl::OkStatus();
  BEVEL_ASSIGN_OR_RETURN(const auto data,
                         r.predictor.BuildDataset(r.nusc, w.tracks, r.options.threads));
  std::vector<estimation::Track> inputs;
  for (const estimation::WindowTracks& t : w.tracks) inputs.push_back(t.input);
  std::vector<Eigen::Matrix2d> covariances;
  absl::StatusOr<std::vector<Eigen::Vector2d>> v =
      r.predictor.PredictTracks(*data, inputs, r.options.batch_size, &covariances);
  if (!v.ok()) {
    return absl::Status(v.status().code(),
                        absl::StrCat("scene ", scene, ": ", v.status().message()));
  }
  const bool with_covariance = r.predictor.meta().model().uncertainty();
  std::map<std::string, TargetSample> targets;  // by sample token
  for (size_t i = 0; i < w.tracks.size(); ++i) {
    const nuscenes::Window& window = *w.tracks[i].window;
    const std::string& token = window.frames(nuscenes::TargetFrameOf(window)).sample_token();
    std::vector<nuscenes::ResultBox>& boxes = r.out->boxes.at(token);
    auto target = targets.find(token);
    if (target == targets.end()) {
      target =
          targets
              .emplace(token, TargetSampleOf(r.nusc, token, boxes, name, input.reference_channel()))
              .first;
    }
    nuscenes::ResultBox& box = boxes[target->second.box_of_id.at(w.track_ids[i])];
    // As the online refiner: a non-finite velocity or covariance keeps the file's.
    if (!(*v)[i].allFinite() || (with_covariance && !covariances[i].allFinite())) {
      ++r.summary->outcomes["non_finite"];
      continue;
    }
    ++r.summary->outcomes["refined"];
    const int target_frame = nuscenes::TargetFrameOf(window);
    r.summary->shrunk += target_frame < config.num_frames - 1 - config.num_future_frames ||
                         window.frames_size() - 1 - target_frame < config.num_future_frames;
    const Eigen::Matrix2d& R = target->second.global_from_ego;
    const Eigen::Vector2d global = R * (*v)[i];
    box.velocity = {global.x(), global.y()};
    box.velocity_covariance.reset();
    if (with_covariance) {
      const Eigen::Matrix2d c = R * covariances[i] * R.transpose();
      box.velocity_covariance = std::array<double, 3>{c(0, 0), c(0, 1), c(1, 1)};
    }
  }
  cost->keyframes = std::max(cost->keyframes, static_cast<int64_t>(data->keyframes().size()));
  cost->rss_mb = std::max(cost->rss_mb, ResidentMb());
  return absl::OkStatus();
}

// The split of the scene's tracks of the refined classes: static ones get velocity 0 and the
// standing attribute, dynamic ones the moving attribute.
void SplitTracksInScene(const Refining& r, int32_t scene) {
  std::map<std::pair<std::string, std::string>, std::vector<nuscenes::ResultBox*>> tracks;
  for (int32_t sample : r.nusc.SceneSamples(scene)) {
    auto it = r.out->boxes.find(r.nusc.samples()[sample].token.ToString());
    if (it == r.out->boxes.end()) continue;
    for (nuscenes::ResultBox& b : it->second) {
      if (std::find(r.names.begin(), r.names.end(), b.name) == r.names.end()) continue;
      tracks[{b.name, b.tracking_id}].push_back(&b);
    }
  }
  for (const auto& [key, boxes] : tracks) {
    std::vector<Eigen::Vector2d> centres;
    for (const nuscenes::ResultBox* b : boxes) {
      centres.emplace_back(b->translation[0], b->translation[1]);
    }
    const estimation::MotionState state =
        estimation::ClassifyTrack(centres, r.options.static_tracks);
    ++r.summary->tracks_by_state[estimation::MotionStateName(state)];
    if (state == estimation::MotionState::kUndecided) continue;
    const std::string attribute = estimation::AttributeOfState(key.first, state);
    for (nuscenes::ResultBox* b : boxes) {
      if (!attribute.empty()) b->attribute_name = attribute;
      if (state != estimation::MotionState::kStatic) continue;
      b->velocity = {0.0, 0.0};
      b->velocity_covariance.reset();
      ++r.summary->static_boxes;
    }
  }
}

}  // namespace

absl::StatusOr<nuscenes::Results> RefineTracksOffline(const nuscenes::NuScenes& nusc,
                                                      const nuscenes::Results& tracking,
                                                      const std::string& checkpoint_path,
                                                      const OfflineOptions& options,
                                                      OfflineSummary* summary) {
  const std::string file = tracking.source.empty() ? "the tracking results" : tracking.source;
  if (!tracking.tracking) {
    return absl::InvalidArgumentError(absl::StrCat(
        file, ": not a tracking results file (its boxes have no tracking_id / tracking_name)"));
  }
  BEVEL_ASSIGN_OR_RETURN(const auto predictor, learning::Predictor::Load(checkpoint_path));
  if (options.set_torch_threads) learning::Predictor::SetIntraOpThreads(options.threads);
  const learning::CheckpointMeta& meta = predictor->meta();
  if (meta.input().num_future_frames() <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        checkpoint_path,
        ": a causal checkpoint (its windows end at their target); whole-track refinement needs "
        "an offline one (InputConfig.num_future_frames > 0). Refine online without --offline"));
  }
  std::vector<std::string> names = options.tracking_names;
  if (names.empty()) names.assign(meta.detection_names().begin(), meta.detection_names().end());
  if (names.empty()) names = {"car"};  // checkpoints from before classes were recorded
  std::set<std::string> seen;
  for (const std::string& name : names) {
    if (!seen.insert(name).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("tracking class '", name, "' given twice: refine it once"));
    }
  }
  *summary = OfflineSummary();
  summary->checkpoint = checkpoint_path;
  summary->tracking_names = names;
  summary->num_frames = meta.input().num_frames();
  summary->num_future_frames = meta.input().num_future_frames();
  summary->boxes = static_cast<int64_t>(tracking.num_boxes());
  nuscenes::Results out = tracking;
  const Refining r{nusc, *predictor, options, names, tracking, &out, summary};
  std::vector<int32_t> scenes;  // those refined, in the scene table's order
  for (size_t scene = 0; scene < nusc.scenes().size(); ++scene) {
    if (options.scenes.empty() || options.scenes.count(nusc.scenes()[scene].name)) {
      scenes.push_back(static_cast<int32_t>(scene));
    }
  }
  for (size_t done = 0; done < scenes.size(); ++done) {
    const int32_t scene = scenes[done];
    const std::string& scene_name = nusc.scenes()[scene].name;
    const absl::Time start = absl::Now();
    SceneCost cost;
    cost.scene = scene_name;
    for (const std::string& name : names) {
      BEVEL_RETURN_IF_ERROR(RefineClassInScene(r, scene_name, name, &cost));
    }
    if (options.static_split) SplitTracksInScene(r, scene);
    cost.seconds = absl::ToDoubleSeconds(absl::Now() - start);
    if (cost.boxes > 0) summary->scenes.push_back(cost);  // the scenes the file has boxes in
    if (options.progress) options.progress(done + 1, scenes.size());
  }
  int64_t counted = 0;
  for (const auto& [outcome, n] : summary->outcomes) counted += n;
  summary->other_class = summary->boxes - counted;
  summary->peak_rss_mb = PeakResidentMb();
  out.source.clear();
  return out;
}

std::string OfflineSummary::ToText() const {
  const int64_t considered = boxes - other_class;
  std::string out = absl::StrCat(
      checkpoint, ", offline (", num_frames - 1 - num_future_frames, " + 1 + ", num_future_frames,
      " keyframes), refining ", absl::StrJoin(tracking_names, ", "), ": ", boxes,
      " boxes: ", other_class, " of other classes or scenes written as they were, and ", considered,
      " refined or kept:\n");
  for (const auto& [name, n] : outcomes) {
    absl::StrAppend(&out, "  ", name, ": ", n,
                    considered > 0 ? absl::StrFormat(" (%.1f %%)", 100.0 * n / considered) : "",
                    "\n");
  }
  absl::StrAppend(&out, "  refined from a shrunk window (near a track's end): ", shrunk, "\n");
  if (!tracks_by_state.empty()) {
    std::vector<std::string> states;
    for (const auto& [state, n] : tracks_by_state) states.push_back(absl::StrCat(n, " ", state));
    absl::StrAppend(&out, "  tracks: ", absl::StrJoin(states, ", "), "; ", static_boxes,
                    " boxes of static tracks set to 0 m/s\n");
  }
  double seconds = 0, max_seconds = 0, max_rss = 0;
  int64_t max_keyframes = 0;
  for (const SceneCost& s : scenes) {
    seconds += s.seconds;
    max_seconds = std::max(max_seconds, s.seconds);
    max_rss = std::max(max_rss, s.rss_mb);
    max_keyframes = std::max(max_keyframes, s.keyframes);
  }
  if (!scenes.empty()) {
    absl::StrAppend(
        &out,
        absl::StrFormat(
            "  %zu scenes: %.2f s a scene on average, %.2f s at most; at most %d keyframes held; "
            "resident memory at most %.0f MB after a scene, peak %.0f MB\n",
            scenes.size(), seconds / static_cast<double>(scenes.size()), max_seconds, max_keyframes,
            max_rss, peak_rss_mb));
  }
  return out;
}

Json OfflineSummary::ToJson() const {
  Json j = {{"boxes", boxes},
            {"other_class", other_class},
            {"shrunk", shrunk},
            {"static_boxes", static_boxes},
            {"num_frames", num_frames},
            {"num_future_frames", num_future_frames},
            {"peak_rss_mb", peak_rss_mb}};
  j["mode"] = "offline";
  j["checkpoint"] = checkpoint;
  j["tracking_names"] = tracking_names;
  j["outcomes"] = Json::object();
  for (const auto& [name, n] : outcomes) j["outcomes"][name] = n;
  auto refined = outcomes.find("refined");
  j["refined"] = refined == outcomes.end() ? 0 : refined->second;
  j["tracks_by_state"] = Json::object();
  for (const auto& [state, n] : tracks_by_state) j["tracks_by_state"][state] = n;
  j["scenes"] = Json::array();
  for (const SceneCost& s : scenes) {
    j["scenes"].push_back({{"scene", s.scene},
                           {"keyframes", s.keyframes},
                           {"windows", s.windows},
                           {"seconds", s.seconds},
                           {"rss_mb", s.rss_mb}});
  }
  return j;
}

}  // namespace bevel::experiments
