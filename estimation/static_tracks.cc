#include "estimation/static_tracks.h"

#include <algorithm>

#include "datasets/nuscenes/results.h"

namespace bevel::estimation {
namespace {

Eigen::Vector2d MeanOf(std::vector<Eigen::Vector2d>::const_iterator begin,
                       std::vector<Eigen::Vector2d>::const_iterator end) {
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  for (auto it = begin; it != end; ++it) sum += *it;
  return sum / static_cast<double>(end - begin);
}

// The component-wise median: robust to a few outlying detections.
Eigen::Vector2d MedianOf(const std::vector<Eigen::Vector2d>& points) {
  Eigen::Vector2d out;
  for (int axis = 0; axis < 2; ++axis) {
    std::vector<double> v;
    for (const Eigen::Vector2d& p : points) v.push_back(p[axis]);
    const size_t mid = v.size() / 2;
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
    out[axis] = v[mid];
    if (v.size() % 2 == 0) {
      out[axis] = 0.5 * (out[axis] + *std::max_element(v.begin(), v.begin() + mid));
    }
  }
  return out;
}

}  // namespace

const char* MotionStateName(MotionState state) {
  switch (state) {
    case MotionState::kStatic:
      return "static";
    case MotionState::kDynamic:
      return "dynamic";
    case MotionState::kUndecided:
      break;
  }
  return "undecided";
}

MotionState ClassifyTrack(const std::vector<Eigen::Vector2d>& centres_m,
                          const StaticTrackConfig& config) {
  // Two boxes at least: one has no displacement.
  if (static_cast<int>(centres_m.size()) < std::max(2, config.min_boxes)) {
    return MotionState::kUndecided;
  }
  for (const Eigen::Vector2d& c : centres_m) {
    if (!c.allFinite()) return MotionState::kUndecided;
  }
  // Halves of a track shorter than twice end_boxes: its ends do not overlap.
  const std::ptrdiff_t n = static_cast<std::ptrdiff_t>(centres_m.size());
  const std::ptrdiff_t k = std::clamp<std::ptrdiff_t>(config.end_boxes, 1, n / 2);
  const double displacement_m = (MeanOf(centres_m.end() - k, centres_m.end()) -
                                 MeanOf(centres_m.begin(), centres_m.begin() + k))
                                    .norm();
  if (!(displacement_m < config.max_displacement_m)) return MotionState::kDynamic;
  const Eigen::Vector2d median = MedianOf(centres_m);
  for (const Eigen::Vector2d& c : centres_m) {
    if (!((c - median).norm() < config.max_spread_m)) return MotionState::kDynamic;
  }
  return MotionState::kStatic;
}

std::string AttributeOfState(const std::string& detection_name, MotionState state) {
  if (state == MotionState::kUndecided) return "";
  // Of each kind the devkit lists, the standing and the moving one: parked (not stopped) for a
  // vehicle, as a whole track that never moved is more likely parked.
  const std::vector<std::string>& listed = nuscenes::AttributesOfClass(detection_name);
  const std::vector<const char*> candidates =
      state == MotionState::kStatic
          ? std::vector<const char*>{"vehicle.parked", "pedestrian.standing", "cycle.without_rider"}
          : std::vector<const char*>{"vehicle.moving", "pedestrian.moving", "cycle.with_rider"};
  for (const char* attribute : candidates) {
    if (std::find(listed.begin(), listed.end(), attribute) != listed.end()) return attribute;
  }
  return "";
}

}  // namespace bevel::estimation
