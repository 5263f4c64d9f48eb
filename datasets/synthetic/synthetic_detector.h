// A synthetic multi-sweep detector over a nuScenes-format dataroot: a detection results file
// (submission format) with car and truck boxes whose centre offsets persist in time and grow as
// a target is occluded, misses, false positives (on clutter among the keyframe's lidar points,
// and anywhere near the ego), confused classes, scores that follow the quality of each box, and
// a velocity that comes from the detector's own boxes over the sweeps (its box now minus its box
// velocity_span_s earlier), not from the label. Deterministic from the config's seed.
//
//   BEVEL_ASSIGN_OR_RETURN(nuscenes::Results results, SyntheticDetections(nusc, config));
#ifndef BEVEL_DATASETS_SYNTHETIC_SYNTHETIC_DETECTOR_H_
#define BEVEL_DATASETS_SYNTHETIC_SYNTHETIC_DETECTOR_H_

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "datasets/synthetic/synthetic.pb.h"

namespace bevel::synthetic {

// Fails when a keyframe's point file cannot be read (the clutter false positives need it).
absl::StatusOr<nuscenes::Results> SyntheticDetections(const nuscenes::NuScenes& nusc,
                                                      const SyntheticDetectorConfig& config);

}  // namespace bevel::synthetic

#endif  // BEVEL_DATASETS_SYNTHETIC_SYNTHETIC_DETECTOR_H_
