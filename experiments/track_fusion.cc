#include "experiments/track_fusion.h"

#include <cmath>
#include <map>
#include <set>

#include "absl/strings/str_cat.h"
#include "estimation/estimators.h"
#include "estimation/fused_tracker.h"

namespace bevel::experiments {
namespace {

struct Running {
  estimation::FusedTracker tracker;
  size_t last_keyframe = 0;
};

bool Fused(const FusionOptions& options, const std::string& name) {
  if (options.tracking_names.empty()) return true;
  for (const std::string& n : options.tracking_names) {
    if (n == name) return true;
  }
  return false;
}

// The box's measurements at its keyframe, seen from `ego_xy` (global, m).
estimation::FusedMeasurement MeasurementOf(const nuscenes::ResultBox& b, int64_t timestamp_us,
                                           const Eigen::Vector2d& ego_xy,
                                           const estimation::EstimatorConfig& estimators,
                                           const FusionOptions& options) {
  estimation::FusedMeasurement m;
  m.timestamp_us = timestamp_us;
  m.centre_xy = {b.translation[0], b.translation[1]};
  m.centre_covariance = options.centre_noise_scale *
                        estimation::MeasurementCovariance(estimators, m.centre_xy, ego_xy);
  const bool has_velocity = std::isfinite(b.velocity[0]) && std::isfinite(b.velocity[1]);
  if (options.use_velocities && has_velocity && b.velocity_covariance.has_value()) {
    const std::array<double, 3>& c = *b.velocity_covariance;
    m.velocity_mps = Eigen::Vector2d(b.velocity[0], b.velocity[1]);
    m.velocity_covariance << c[0], c[1], c[1], c[2];
  }
  return m;
}

// A run of one track's boxes at consecutive keyframes, seen from each keyframe's ego position.
struct Segment {
  std::vector<nuscenes::ResultBox*> boxes;
  estimation::Track track;  // global frame: the centres, and ego_xy the ego's position
  size_t last_keyframe = 0;
};

// Kalman + RTS over the segment's centres; the smoothed velocity and its covariance per box.
void SmoothSegment(const estimation::EstimatorConfig& estimators, const FusionOptions& options,
                   Segment* segment) {
  std::vector<Eigen::Matrix2d> R;
  for (const estimation::TrackFrame& f : segment->track) {
    R.push_back(options.centre_noise_scale *
                estimation::MeasurementCovariance(estimators, {f.box.x, f.box.y}, f.ego_xy));
  }
  std::vector<Eigen::Matrix4d> P;
  const std::vector<Eigen::Vector4d> x =
      estimation::KalmanRtsStates(estimators, segment->track, &R, &P);
  for (size_t k = 0; k < segment->boxes.size(); ++k) {
    const Eigen::Matrix2d Pv = P[k].bottomRightCorner<2, 2>();
    segment->boxes[k]->velocity = {x[k][2], x[k][3]};
    segment->boxes[k]->velocity_covariance =
        std::array<double, 3>{Pv(0, 0), 0.5 * (Pv(0, 1) + Pv(1, 0)), Pv(1, 1)};
  }
}

}  // namespace

absl::StatusOr<nuscenes::Results> FuseTracking(const nuscenes::NuScenes& nusc,
                                               const nuscenes::Results& tracking,
                                               const estimation::EstimatorConfig& estimators,
                                               const FusionOptions& options,
                                               FusionSummary* summary) {
  if (!tracking.tracking) {
    return absl::InvalidArgumentError(
        absl::StrCat(tracking.source, ": not a tracking file (no tracking_id)"));
  }
  if (options.smooth && options.use_velocities) {
    return absl::InvalidArgumentError(
        "smoothing (offline) fuses the centres only: the velocities must not be used");
  }
  FusionSummary local;
  FusionSummary& s = summary != nullptr ? *summary : local;
  s = FusionSummary();
  nuscenes::Results out = tracking;
  std::set<std::string> visited;
  for (int32_t scene = 0; scene < static_cast<int32_t>(nusc.scenes().size()); ++scene) {
    const std::vector<int32_t> samples = nusc.SceneSamples(scene);
    std::map<std::string, Running> running;
    std::map<std::string, Segment> segments;  // smooth: each track's current run
    for (size_t j = 0; j < samples.size(); ++j) {
      const nuscenes::Sample& sample = nusc.samples()[samples[j]];
      const std::string token = sample.token.ToString();
      const auto it = out.boxes.find(token);
      if (it == out.boxes.end()) continue;
      visited.insert(token);
      const int32_t sd = nusc.SampleDataOf(samples[j], options.reference_channel);
      if (sd == nuscenes::kNone) {
        return absl::NotFoundError(
            absl::StrCat("sample ", token, " has no ", options.reference_channel));
      }
      const auto& ego = nusc.ego_poses()[nusc.sample_data()[sd].ego_pose].translation;
      const Eigen::Vector2d ego_xy(ego[0], ego[1]);
      std::set<std::string> seen;
      for (size_t i = 0; i < it->second.size(); ++i) {
        nuscenes::ResultBox& b = it->second[i];
        if (!Fused(options, b.name)) continue;
        const std::string key = absl::StrCat(b.name, "/", b.tracking_id);
        if (!seen.insert(key).second) {
          return absl::InvalidArgumentError(
              absl::StrCat(tracking.source, ": results[\"", token, "\"][", i, "]: tracking_id \"",
                           b.tracking_id, "\" appears twice in the sample for ", b.name));
        }
        if (options.smooth) {
          auto seg = segments.find(key);
          if (seg == segments.end() || seg->second.last_keyframe + 1 != j) {
            if (seg != segments.end()) SmoothSegment(estimators, options, &seg->second);
            seg = segments.insert_or_assign(key, Segment()).first;
            ++s.track_restarts;
          }
          estimation::TrackFrame f;
          f.timestamp_us = sample.timestamp_us;
          f.ego_xy = ego_xy;
          f.box.x = b.translation[0];
          f.box.y = b.translation[1];
          seg->second.track.push_back(f);
          seg->second.boxes.push_back(&b);
          seg->second.last_keyframe = j;
          ++s.boxes;
          continue;
        }
        auto r = running.find(key);
        if (r == running.end() || r->second.last_keyframe + 1 != j) {
          r = running.insert_or_assign(key, Running{estimation::FusedTracker(estimators), j}).first;
          ++s.track_restarts;
        }
        const estimation::FusedMeasurement m =
            MeasurementOf(b, sample.timestamp_us, ego_xy, estimators, options);
        const Eigen::Vector4d x = r->second.tracker.Update(m);
        r->second.last_keyframe = j;
        const Eigen::Matrix2d P = r->second.tracker.covariance().bottomRightCorner<2, 2>();
        b.velocity = {x[2], x[3]};
        b.velocity_covariance = std::array<double, 3>{P(0, 0), 0.5 * (P(0, 1) + P(1, 0)), P(1, 1)};
        ++s.boxes;
        s.with_velocity += m.velocity_mps.has_value();
      }
    }
    for (auto& [key, segment] : segments) SmoothSegment(estimators, options, &segment);
  }
  for (const auto& [token, boxes] : out.boxes) {
    if (!visited.count(token) && !boxes.empty()) {
      return absl::NotFoundError(
          absl::StrCat(tracking.source, ": sample \"", token, "\" is in no scene of the dataroot"));
    }
  }
  return out;
}

}  // namespace bevel::experiments
