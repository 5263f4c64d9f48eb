#include "experiments/track_replay.h"

#include <algorithm>
#include <unordered_map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/point_cloud.h"

namespace bevel::experiments {
namespace {

refiner::Pose PoseOf(const std::array<double, 3>& translation,
                     const std::array<double, 4>& rotation) {
  refiner::Pose p;
  p.translation_m = translation;
  p.rotation_wxyz = rotation;
  return p;
}

}  // namespace

absl::Status ReplayScenes(const nuscenes::NuScenes& nusc, const std::string& channel,
                          refiner::Refiner* refiner, const TracksAt& tracks_at,
                          const OnResults& on_results,
                          const std::function<void(size_t, size_t)>& progress,
                          const std::function<bool(int32_t scene)>& include) {
  const size_t scenes = nusc.scenes().size();
  for (size_t scene = 0; scene < scenes; ++scene) {
    if (include && !include(static_cast<int32_t>(scene))) continue;
    const std::vector<int32_t> samples = nusc.SceneSamples(static_cast<int32_t>(scene));
    if (samples.empty()) continue;
    std::vector<int32_t> keyframe_sd;
    for (int32_t s : samples) {
      const int32_t sd = nusc.SampleDataOf(s, channel);
      if (sd == nuscenes::kNone) {
        return absl::NotFoundError(absl::StrCat("sample ", nusc.samples()[s].token.ToString(),
                                                " has no keyframe ", channel, " sample_data"));
      }
      keyframe_sd.push_back(sd);
    }
    const nuscenes::CalibratedSensor& calibration =
        nusc.calibrated_sensors()[nusc.sample_data()[keyframe_sd.front()].calibrated_sensor];
    BEVEL_RETURN_IF_ERROR(refiner->Reset(PoseOf(calibration.translation, calibration.rotation)));
    // The sweeps a first keyframe's BEV stacks, then every sweep to the last keyframe.
    int32_t sd = keyframe_sd.front();
    for (int k = 1; k < refiner->nsweeps() && nusc.sample_data()[sd].prev != nuscenes::kNone; ++k) {
      sd = nusc.sample_data()[sd].prev;
    }
    size_t next_keyframe = 0;
    for (; sd != nuscenes::kNone && next_keyframe < keyframe_sd.size();
         sd = nusc.sample_data()[sd].next) {
      const nuscenes::SampleData& record = nusc.sample_data()[sd];
      const nuscenes::CalibratedSensor& c = nusc.calibrated_sensors()[record.calibrated_sensor];
      if (c.translation != calibration.translation || c.rotation != calibration.rotation) {
        return absl::InvalidArgumentError(
            absl::StrCat("sample_data ", record.token.ToString(), " (", nusc.PathOf(record),
                         "): its calibration differs from its scene's first keyframe's"));
      }
      BEVEL_ASSIGN_OR_RETURN(const nuscenes::PointCloud cloud,
                             nuscenes::ReadPcdBin(nusc.PathOf(record)));
      const nuscenes::EgoPose& ego = nusc.ego_poses()[record.ego_pose];
      BEVEL_RETURN_IF_ERROR(refiner->AddSweep(cloud.xyzi.data(), cloud.size(),
                                              PoseOf(ego.translation, ego.rotation),
                                              record.timestamp_us));
      if (sd != keyframe_sd[next_keyframe]) continue;
      const int32_t sample = samples[next_keyframe++];
      BEVEL_ASSIGN_OR_RETURN(const std::vector<refiner::Track> tracks, tracks_at(sample));
      absl::StatusOr<std::vector<refiner::Result>> results =
          refiner->Refine(record.timestamp_us, tracks);
      if (!results.ok()) {
        return absl::Status(results.status().code(),
                            absl::StrCat("sample ", nusc.samples()[sample].token.ToString(), ": ",
                                         results.status().message()));
      }
      on_results(sample, tracks, *results);
    }
    if (next_keyframe != keyframe_sd.size()) {
      return absl::DataLossError(
          absl::StrCat("scene ", nusc.scenes()[scene].name, ": the ", channel,
                       " sweeps' next links do not reach its keyframe ", next_keyframe + 1));
    }
    if (progress) progress(scene + 1, scenes);
  }
  return absl::OkStatus();
}

refiner::Track TrackOf(const nuscenes::ResultBox& box) {
  refiner::Track t;
  t.track_id = absl::StrCat(box.name, "/", box.tracking_id);  // an id is a track within a class
  t.box.center_m = box.translation;
  t.box.size_wlh_m = box.size_wlh;
  t.box.rotation_wxyz = box.rotation;
  t.score = box.score;
  if (std::isfinite(box.velocity[0]) && std::isfinite(box.velocity[1])) {
    t.velocity_mps = box.velocity;
  }
  return t;
}

int64_t ReplaySummary::refined() const {
  auto it = outcomes.find(refiner::OutcomeName(refiner::Outcome::kRefined));
  return it == outcomes.end() ? 0 : it->second;
}

std::string ReplaySummary::ToText() const {
  const int64_t considered = boxes - other_class;
  std::string out =
      absl::StrCat(checkpoint.empty() ? "" : absl::StrCat(checkpoint, ", "), "refining ",
                   absl::StrJoin(tracking_names, ", "), ": ", boxes, " boxes: ", other_class,
                   " of other classes written as they were, and ", considered, " replayed:\n");
  for (const auto& [name, n] : outcomes) {
    absl::StrAppend(&out, "  ", name, ": ", n,
                    considered > 0 ? absl::StrCat(" (", 100.0 * n / considered, " %)") : "", "\n");
  }
  return out;
}

Json ReplaySummary::ToJson() const {
  Json j = {{"boxes", boxes}, {"other_class", other_class}, {"refined", refined()}};
  j["checkpoint"] = checkpoint;
  j["tracking_names"] = tracking_names;
  j["outcomes"] = Json::object();
  for (const auto& [name, n] : outcomes) j["outcomes"][name] = n;
  return j;
}

namespace {

// RefineTracking with the refiner of `checkpoint` made already: the boxes of
// options.tracking_names, or of the classes it was trained on.
absl::StatusOr<nuscenes::Results> RefineWith(
    const nuscenes::NuScenes& nusc, const nuscenes::Results& tracking, refiner::Refiner* refiner,
    const std::string& checkpoint, const ReplayOptions& options, ReplaySummary* summary,
    std::map<std::string, std::vector<std::string>>* box_outcomes) {
  const std::string file = tracking.source.empty() ? "the tracking results" : tracking.source;
  if (!tracking.tracking) {
    return absl::InvalidArgumentError(absl::StrCat(
        file, ": not a tracking results file (its boxes have no tracking_id / tracking_name)"));
  }
  nuscenes::Results out = tracking;
  const std::vector<std::string>& names =
      options.tracking_names.empty() ? refiner->classes() : options.tracking_names;
  *summary = ReplaySummary();
  summary->checkpoint = checkpoint;
  summary->tracking_names = names;
  summary->boxes = static_cast<int64_t>(tracking.num_boxes());
  auto refined_class = [&](const std::string& name) {
    return std::find(names.begin(), names.end(), name) != names.end();
  };
  // Which box of the file each track of a keyframe is.
  std::vector<int> box_of_track;
  const TracksAt tracks_at = [&](int32_t sample) -> absl::StatusOr<std::vector<refiner::Track>> {
    std::vector<refiner::Track> tracks;
    box_of_track.clear();
    auto it = tracking.boxes.find(nusc.samples()[sample].token.ToString());
    if (it == tracking.boxes.end()) return tracks;
    std::unordered_map<std::string, int> seen;
    for (size_t b = 0; b < it->second.size(); ++b) {
      const nuscenes::ResultBox& box = it->second[b];
      if (!refined_class(box.name)) continue;
      refiner::Track track = TrackOf(box);
      // ValidateResults refuses these first; a track is an id within its class.
      if (auto [first, inserted] = seen.emplace(track.track_id, static_cast<int>(b)); !inserted) {
        return absl::InvalidArgumentError(absl::StrCat(file, ": sample ", it->first, " box ", b,
                                                       ": tracking_id '", box.tracking_id,
                                                       "' is also box ", first->second, "'s"));
      }
      tracks.push_back(std::move(track));
      box_of_track.push_back(static_cast<int>(b));
    }
    return tracks;
  };
  const OnResults on_results = [&](int32_t sample, const std::vector<refiner::Track>&,
                                   const std::vector<refiner::Result>& results) {
    const std::string token = nusc.samples()[sample].token.ToString();
    std::vector<nuscenes::ResultBox>& boxes = out.boxes[token];
    std::vector<std::string>* outcomes = nullptr;
    if (box_outcomes != nullptr) {
      outcomes = &(*box_outcomes)[token];
      outcomes->assign(boxes.size(), "");
    }
    for (size_t t = 0; t < results.size(); ++t) {
      const refiner::Result& r = results[t];
      ++summary->outcomes[refiner::OutcomeName(r.outcome)];
      if (outcomes != nullptr) (*outcomes)[box_of_track[t]] = refiner::OutcomeName(r.outcome);
      if (r.outcome != refiner::Outcome::kRefined) continue;
      boxes[box_of_track[t]].velocity = r.velocity_mps;
      // A covariance model's uncertainty; a file refined by one without keeps none.
      boxes[box_of_track[t]].velocity_covariance = r.velocity_covariance_mps2;
    }
  };
  const auto include = [&](int32_t scene) {
    return options.scenes.empty() || options.scenes.count(nusc.scenes()[scene].name) > 0;
  };
  BEVEL_RETURN_IF_ERROR(ReplayScenes(nusc, options.channel, refiner, tracks_at, on_results,
                                     options.progress, include));
  int64_t counted = 0;
  for (const auto& [name, n] : summary->outcomes) counted += n;
  summary->other_class = summary->boxes - counted;
  out.source.clear();
  return out;
}

}  // namespace

absl::StatusOr<nuscenes::Results> RefineTracking(
    const nuscenes::NuScenes& nusc, const nuscenes::Results& tracking,
    const std::string& checkpoint_path, const ReplayOptions& options, ReplaySummary* summary,
    std::map<std::string, std::vector<std::string>>* box_outcomes) {
  BEVEL_ASSIGN_OR_RETURN(std::unique_ptr<refiner::Refiner> refiner,
                         refiner::Refiner::Create(checkpoint_path, options.refiner));
  return RefineWith(nusc, tracking, refiner.get(), checkpoint_path, options, summary, box_outcomes);
}

absl::StatusOr<nuscenes::Results> RefineTrackingPerClass(
    const nuscenes::NuScenes& nusc, const nuscenes::Results& tracking,
    const std::vector<std::string>& checkpoints, const ReplayOptions& options,
    std::vector<ReplaySummary>* summaries) {
  if (!options.tracking_names.empty() && checkpoints.size() > 1) {
    return absl::InvalidArgumentError(
        "with several checkpoints each refines the classes it was trained on; give no "
        "tracking classes");
  }
  std::vector<std::unique_ptr<refiner::Refiner>> refiners;
  std::map<std::string, std::string> checkpoint_of;  // class -> the checkpoint refining it
  for (const std::string& path : checkpoints) {
    BEVEL_ASSIGN_OR_RETURN(refiners.emplace_back(),
                           refiner::Refiner::Create(path, options.refiner));
    for (const std::string& name : refiners.back()->classes()) {
      if (auto [it, fresh] = checkpoint_of.emplace(name, path); !fresh) {
        return absl::InvalidArgumentError(absl::StrCat(path, " and ", it->second,
                                                       " were both trained on ", name,
                                                       "; give one checkpoint per class"));
      }
    }
  }
  nuscenes::Results out = tracking;
  summaries->assign(checkpoints.size(), ReplaySummary());
  for (size_t i = 0; i < checkpoints.size(); ++i) {
    out.source = tracking.source;  // the errors name the user's file
    BEVEL_ASSIGN_OR_RETURN(out, RefineWith(nusc, out, refiners[i].get(), checkpoints[i], options,
                                           &(*summaries)[i], nullptr));
  }
  return out;
}

absl::StatusOr<TrackingScore> ScoreRefinedTracks(
    const nuscenes::NuScenes& nusc, const nuscenes::Results& tracking,
    const nuscenes::Results& refined,
    const std::map<std::string, std::vector<std::string>>& box_outcomes,
    const std::set<std::string>& scenes, const std::string& category, double match_m,
    const estimation::BootstrapConfig& bootstrap) {
  std::vector<double> tracker, refined_errors, difference;
  std::vector<std::string> instance_of, scene_of;
  const std::string refined_name = refiner::OutcomeName(refiner::Outcome::kRefined);
  for (size_t scene = 0; scene < nusc.scenes().size(); ++scene) {
    if (!scenes.count(nusc.scenes()[scene].name)) continue;
    for (int32_t sample : nusc.SceneSamples(static_cast<int32_t>(scene))) {
      const std::string token = nusc.samples()[sample].token.ToString();
      auto outcomes = box_outcomes.find(token);
      if (outcomes == box_outcomes.end()) continue;
      const std::vector<nuscenes::ResultBox>& before = tracking.boxes.at(token);
      const std::vector<nuscenes::ResultBox>& after = refined.boxes.at(token);
      for (size_t b = 0; b < before.size(); ++b) {
        if (outcomes->second[b] != refined_name) continue;
        int32_t best = nuscenes::kNone;
        double best_m = match_m;
        for (int32_t a : nusc.SampleAnnotations(sample)) {
          const nuscenes::SampleAnnotation& ann = nusc.sample_annotations()[a];
          if (nusc.CategoryNameOf(ann) != category) continue;
          const double d = std::hypot(ann.translation[0] - before[b].translation[0],
                                      ann.translation[1] - before[b].translation[1]);
          if (d <= best_m) {
            best_m = d;
            best = a;
          }
        }
        if (best == nuscenes::kNone) continue;
        const Eigen::Vector3d truth = nuscenes::BoxVelocity(nusc, best);
        if (!truth.allFinite()) continue;
        auto error = [&](const nuscenes::ResultBox& box) {
          return std::hypot(box.velocity[0] - truth.x(), box.velocity[1] - truth.y());
        };
        if (!std::isfinite(error(before[b]))) continue;  // a file's NaN "no velocity"
        tracker.push_back(error(before[b]));
        refined_errors.push_back(error(after[b]));
        difference.push_back(refined_errors.back() - tracker.back());
        instance_of.push_back(
            nusc.instances()[nusc.sample_annotations()[best].instance].token.ToString());
        scene_of.push_back(nusc.scenes()[scene].name);
      }
    }
  }
  TrackingScore score;
  score.boxes = static_cast<int64_t>(tracker.size());
  if (tracker.empty()) return score;
  const estimation::InstanceBootstrap boot(instance_of, bootstrap);
  score.instances = boot.instances();
  auto mean = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return s / static_cast<double>(v.size());
  };
  score.tracker_mps = mean(tracker);
  score.refined_mps = mean(refined_errors);
  score.tracker_ci = boot.MeanInterval(tracker);
  score.refined_ci = boot.MeanInterval(refined_errors);
  score.difference_ci = boot.MeanInterval(difference);
  const estimation::InstanceBootstrap scene_boot(scene_of, bootstrap);
  score.scenes = scene_boot.instances();
  score.difference_scene_ci = scene_boot.MeanInterval(difference);
  return score;
}

std::string TrackingScore::Markdown() const {
  if (boxes == 0) return "No refined box matched an annotation.\n";
  auto ci = [](const estimation::Interval& i) {
    return absl::StrFormat("[%.3f, %.3f]", i.lo, i.hi);
  };
  std::string out = absl::StrFormat(
      "| velocity of the same %d boxes (%d instances) | mean error (m/s) | 95 %% interval |\n"
      "|---|---|---|\n"
      "| the tracker's own | %.3f | %s |\n"
      "| refined (online refiner) | %.3f | %s |\n"
      "| refined - tracker | %.3f | %s; over %d scenes %s |\n",
      boxes, instances, tracker_mps, ci(tracker_ci), refined_mps, ci(refined_ci),
      refined_mps - tracker_mps, ci(difference_ci), scenes, ci(difference_scene_ci));
  const int side = difference_ci.SideOfZero();
  const char* verdict = side < 0   ? "the refined velocities are better"
                        : side > 0 ? "the tracker's own velocities are better"
                                   : "neither is better at 95 %";
  const char* scenes_too = side == 0 ? ""
                           : difference_scene_ci.SideOfZero() == side
                               ? ", over scenes too"
                               : "; over scenes it contains 0";
  absl::StrAppend(&out, "\nOn these boxes ", verdict, " (interval of the paired difference",
                  scenes_too, ").\n");
  return out;
}

Json TrackingScore::ToJson() const {
  return {{"boxes", boxes},
          {"instances", instances},
          {"tracker_mps", FiniteOrNull(tracker_mps)},
          {"refined_mps", FiniteOrNull(refined_mps)},
          {"tracker_ci", {FiniteOrNull(tracker_ci.lo), FiniteOrNull(tracker_ci.hi)}},
          {"refined_ci", {FiniteOrNull(refined_ci.lo), FiniteOrNull(refined_ci.hi)}},
          {"difference_ci", {FiniteOrNull(difference_ci.lo), FiniteOrNull(difference_ci.hi)}},
          {"scenes", scenes},
          {"difference_scene_ci",
           {FiniteOrNull(difference_scene_ci.lo), FiniteOrNull(difference_scene_ci.hi)}}};
}

}  // namespace bevel::experiments
