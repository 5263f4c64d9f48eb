#include "estimation/target_points.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "datasets/nuscenes/sweeps.h"
#include "datasets/nuscenes/token.h"
#include "datasets/nuscenes/windows.h"

namespace bevel::estimation {
namespace {

// 0.45 s at 18 m/s.
constexpr double kEarlierSweepMarginM = 8.0;

}  // namespace

TargetPointSource::TargetPointSource(const nuscenes::NuScenes& nusc,
                                     const LidarEstimatorConfig& config,
                                     const std::string& reference_channel, size_t cache_keyframes)
    : nusc_(nusc),
      config_(config),
      channel_(reference_channel),
      capacity_(std::max<size_t>(1, cache_keyframes)) {}

absl::StatusOr<std::shared_ptr<const nuscenes::PointCloud>> TargetPointSource::Keyframe(
    int32_t sample, int nsweeps) const {
  const int64_t key = static_cast<int64_t>(sample) * 1000 + nsweeps;
  {
    std::lock_guard<std::mutex> lock(mu_);
    const auto it = cache_.find(key);
    if (it != cache_.end()) {
      recency_.splice(recency_.begin(), recency_, it->second.second);
      return it->second.first;
    }
  }
  nuscenes::SweepOptions options;
  options.channel = channel_;
  options.nsweeps = nsweeps;
  options.frame = nuscenes::SweepFrame::kReferenceEgo;
  absl::StatusOr<nuscenes::PointCloud> cloud = nuscenes::AccumulateSweeps(nusc_, sample, options);
  if (!cloud.ok()) return cloud.status();
  auto shared = std::make_shared<const nuscenes::PointCloud>(*std::move(cloud));
  std::lock_guard<std::mutex> lock(mu_);
  if (cache_.find(key) == cache_.end()) {
    recency_.push_front(key);
    cache_[key] = {shared, recency_.begin()};
    while (cache_.size() > capacity_) {
      cache_.erase(recency_.back());
      recency_.pop_back();
    }
  }
  return shared;
}

absl::StatusOr<std::vector<TargetPoints>> TargetPointSource::Gather(const nuscenes::Window& window,
                                                                    const Track& noisy) const {
  if (window.frames_size() != static_cast<int>(noisy.size()) || noisy.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("window ", window.id(), ": ",
                                                   window.frames_size(), " frames but ",
                                                   noisy.size(), " noisy boxes"));
  }
  auto sample_of = [&](const nuscenes::WindowFrame& f) -> absl::StatusOr<int32_t> {
    auto token = nuscenes::Token::Parse(f.sample_token());
    if (!token.ok()) return token.status();
    const int32_t sample = nusc_.FindSample(*token);
    if (sample == nuscenes::kNone || nusc_.SampleDataOf(sample, channel_) == nuscenes::kNone) {
      return absl::NotFoundError(absl::StrCat("window ", window.id(), ": sample ", f.sample_token(),
                                              " has no ", channel_));
    }
    return sample;
  };
  // Every point moves into the target keyframe's ego frame (the final one's, causal).
  const int target = nuscenes::TargetFrameOf(window);
  if (target < 0 || target >= window.frames_size()) {
    return absl::InvalidArgumentError(absl::StrCat("window ", window.id(), ": target_frame ",
                                                   target, " is outside its ", window.frames_size(),
                                                   " frames"));
  }
  auto target_sample = sample_of(window.frames(target));
  if (!target_sample.ok()) return target_sample.status();
  const geometry::RigidTransform target_from_global =
      nuscenes::GlobalFromEgo(nusc_,
                              nusc_.sample_data()[nusc_.SampleDataOf(*target_sample, channel_)])
          .inverse();
  std::vector<TargetPoints> out(noisy.size());
  for (size_t k = 0; k < noisy.size(); ++k) {
    auto sample = sample_of(window.frames(static_cast<int>(k)));
    if (!sample.ok()) return sample.status();
    const bool at_target = static_cast<int>(k) == target;
    auto cloud = Keyframe(*sample, at_target ? config_.nsweeps() : 1);
    if (!cloud.ok()) {
      return absl::Status(cloud.status().code(), absl::StrCat("window ", window.id(), " frame ", k,
                                                              ": ", cloud.status().message()));
    }
    const geometry::RigidTransform target_from_k =
        target_from_global *
        nuscenes::GlobalFromEgo(nusc_, nusc_.sample_data()[nusc_.SampleDataOf(*sample, channel_)]);
    // Select in frame k (the noisy centre moved there), move only the kept points.
    const geometry::RigidTransform k_from_target = target_from_k.inverse();
    const TrackFrame& f = noisy[k];
    const Eigen::Vector3d centre_k = k_from_target * Eigen::Vector3d(f.box.x, f.box.y, f.box.z);
    const double radius = SearchRadius(config_, f) + 1.0;
    const double r2 = radius * radius;
    // Earlier sweeps saw the target up to half a second back along its path.
    const double r2_earlier = (radius + kEarlierSweepMarginM) * (radius + kEarlierSweepMarginM);
    const nuscenes::PointCloud& pc = **cloud;
    // The within-keyframe motion reads the keyframe sweep and the earliest flow_sweeps ones.
    float earliest_lag = 0;
    for (float lag : pc.time_lag_s) earliest_lag = std::max(earliest_lag, lag);
    const float flow_from_lag =
        earliest_lag - 0.05f * static_cast<float>(config_.flow_sweeps() - 1) - 0.025f;
    for (size_t i = 0; i < pc.size(); ++i) {
      const double dx = pc.x(i) - centre_k.x(), dy = pc.y(i) - centre_k.y();
      const bool keyframe_sweep = pc.time_lag_s.empty() || pc.time_lag_s[i] < kKeyframeSweepLagS;
      if (!keyframe_sweep && pc.time_lag_s[i] < flow_from_lag) continue;
      if (dx * dx + dy * dy > (keyframe_sweep ? r2 : r2_earlier)) continue;
      out[k].xyz.push_back(target_from_k * Eigen::Vector3d(pc.x(i), pc.y(i), pc.z(i)));
      out[k].time_lag_s.push_back(pc.time_lag_s.empty() ? 0.0 : pc.time_lag_s[i]);
    }
  }
  return out;
}

}  // namespace bevel::estimation
