// The `paper` detector grade: SPEC.md section 7's box noise (estimation/box_noise.h, the noise
// the paper's model trains and is tested on, independent per frame) on every car annotation of
// every keyframe, as a tracking file with perfect detection and association (one track per
// instance, no false positive, a score that falls with range: 1 / (1 + range / 20 m)), and a
// velocity by finite difference over the track's
// last two noisy boxes; a track's first box has velocity 0, as a tracker reports a new track.
// The lidar and camera grades live in datasets/synthetic (SyntheticDetectorConfig.grade); this
// one needs the estimation layer's noise, so it lives here.
#ifndef BEVEL_EXPERIMENTS_PAPER_GRADE_H_
#define BEVEL_EXPERIMENTS_PAPER_GRADE_H_

#include <cstdint>

#include "absl/status/statusor.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "estimation/estimation.pb.h"

namespace bevel::experiments {

// `noise` is resolved here (its defaults: s = 0.5). Deterministic from `seed`.
absl::StatusOr<nuscenes::Results> PaperGradeTracks(const nuscenes::NuScenes& nusc,
                                                   estimation::NoiseConfig noise, uint64_t seed);

}  // namespace bevel::experiments

#endif  // BEVEL_EXPERIMENTS_PAPER_GRADE_H_
