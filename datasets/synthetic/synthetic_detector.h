// A synthetic detector over a nuScenes-format dataroot: a detection results file (submission
// format) whose car boxes are the annotations with persistent offsets, misses and false
// positives, and a velocity head with its own errors. Deterministic from the config's seed.
#ifndef BEVEL_DATASETS_SYNTHETIC_SYNTHETIC_DETECTOR_H_
#define BEVEL_DATASETS_SYNTHETIC_SYNTHETIC_DETECTOR_H_

#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/results.h"
#include "datasets/synthetic/synthetic.pb.h"

namespace bevel::synthetic {

nuscenes::Results SyntheticDetections(const nuscenes::NuScenes& nusc,
                                      const SyntheticDetectorConfig& config);

}  // namespace bevel::synthetic

#endif  // BEVEL_DATASETS_SYNTHETIC_SYNTHETIC_DETECTOR_H_
