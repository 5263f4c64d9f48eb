#include "experiments/track_replay.h"

#include <algorithm>
#include <unordered_map>

#include "absl/strings/str_cat.h"
#include "datasets/nuscenes/point_cloud.h"
#include "tools/base/status_macros.h"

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
                          const std::function<void(size_t, size_t)>& progress) {
  const size_t scenes = nusc.scenes().size();
  for (size_t scene = 0; scene < scenes; ++scene) {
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

int64_t ReplaySummary::refined() const {
  auto it = outcomes.find(refiner::OutcomeName(refiner::Outcome::kRefined));
  return it == outcomes.end() ? 0 : it->second;
}

std::string ReplaySummary::ToText() const {
  const int64_t considered = boxes - other_class;
  std::string out =
      absl::StrCat(boxes, " boxes: ", other_class, " of other classes written as they were, and ",
                   considered, " replayed:\n");
  for (const auto& [name, n] : outcomes) {
    absl::StrAppend(&out, "  ", name, ": ", n,
                    considered > 0 ? absl::StrCat(" (", 100.0 * n / considered, " %)") : "", "\n");
  }
  return out;
}

Json ReplaySummary::ToJson() const {
  Json j = {{"boxes", boxes}, {"other_class", other_class}, {"refined", refined()}};
  j["outcomes"] = Json::object();
  for (const auto& [name, n] : outcomes) j["outcomes"][name] = n;
  return j;
}

absl::StatusOr<nuscenes::Results> RefineTracking(const nuscenes::NuScenes& nusc,
                                                 const nuscenes::Results& tracking,
                                                 const std::string& checkpoint_path,
                                                 const ReplayOptions& options,
                                                 ReplaySummary* summary) {
  const std::string file = tracking.source.empty() ? "the tracking results" : tracking.source;
  if (!tracking.tracking) {
    return absl::InvalidArgumentError(absl::StrCat(
        file, ": not a tracking results file (its boxes have no tracking_id / tracking_name)"));
  }
  BEVEL_ASSIGN_OR_RETURN(std::unique_ptr<refiner::Refiner> refiner,
                         refiner::Refiner::Create(checkpoint_path, options.refiner));
  nuscenes::Results out = tracking;
  *summary = ReplaySummary();
  summary->boxes = static_cast<int64_t>(tracking.num_boxes());
  auto refined_class = [&](const std::string& name) {
    return std::find(options.tracking_names.begin(), options.tracking_names.end(), name) !=
           options.tracking_names.end();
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
      if (auto [first, inserted] = seen.emplace(box.tracking_id, static_cast<int>(b)); !inserted) {
        return absl::InvalidArgumentError(absl::StrCat(file, ": sample ", it->first, " box ", b,
                                                       ": tracking_id '", box.tracking_id,
                                                       "' is also box ", first->second, "'s"));
      }
      refiner::Track t;
      t.track_id = box.tracking_id;
      t.box.center_m = box.translation;
      t.box.size_wlh_m = box.size_wlh;
      t.box.rotation_wxyz = box.rotation;
      t.score = box.score;
      if (std::isfinite(box.velocity[0]) && std::isfinite(box.velocity[1])) {
        t.velocity_mps = box.velocity;
      }
      tracks.push_back(std::move(t));
      box_of_track.push_back(static_cast<int>(b));
    }
    return tracks;
  };
  const OnResults on_results = [&](int32_t sample, const std::vector<refiner::Track>&,
                                   const std::vector<refiner::Result>& results) {
    std::vector<nuscenes::ResultBox>& boxes = out.boxes[nusc.samples()[sample].token.ToString()];
    for (size_t t = 0; t < results.size(); ++t) {
      const refiner::Result& r = results[t];
      ++summary->outcomes[refiner::OutcomeName(r.outcome)];
      if (r.outcome == refiner::Outcome::kRefined) boxes[box_of_track[t]].velocity = r.velocity_mps;
    }
  };
  BEVEL_RETURN_IF_ERROR(
      ReplayScenes(nusc, options.channel, refiner.get(), tracks_at, on_results, options.progress));
  int64_t counted = 0;
  for (const auto& [name, n] : summary->outcomes) counted += n;
  summary->other_class = summary->boxes - counted;
  out.source.clear();
  return out;
}

}  // namespace bevel::experiments
