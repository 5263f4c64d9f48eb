// Predictions that are the ground truth, for tests of the devkit's metrics: what a perfect
// detector would submit.
#ifndef BEVEL_DATASETS_NUSCENES_TEST_PERFECT_RESULTS_H_
#define BEVEL_DATASETS_NUSCENES_TEST_PERFECT_RESULTS_H_

#include <cstdint>
#include <functional>

#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"

namespace bevel::nuscenes::testing {

// The meta block of a lidar-only submission.
inline constexpr char kLidarMeta[] =
    R"({"use_camera":false,"use_lidar":true,"use_radar":false,"use_map":false,"use_external":false})";

// Every sample, and every annotation of a detection class (DetectionNameOf) as a prediction:
// its box, box_velocity, its first attribute (or none), score 0.9. `edit` may change or drop
// (return false) each; it gets the annotation's index.
Results PerfectResults(const NuScenes& nusc,
                       const std::function<bool(int32_t, ResultBox*)>& edit = nullptr);

}  // namespace bevel::nuscenes::testing

#endif  // BEVEL_DATASETS_NUSCENES_TEST_PERFECT_RESULTS_H_
