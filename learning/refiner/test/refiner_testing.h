// Checkpoints for the refiner's tests, example and benchmarks: a model of the given input and
// model configs with seeded random weights and a plausible normalization (what the latency
// and the plumbing depend on; no training needed).
#ifndef BEVEL_LEARNING_REFINER_TEST_REFINER_TESTING_H_
#define BEVEL_LEARNING_REFINER_TEST_REFINER_TESTING_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "learning/learning.pb.h"

namespace bevel::refiner::testing {

// `input` and `model` are resolved here. Normalization: BEV and crop channels mean 0, std 1;
// box features and targets mean 0 and stds of their typical size (positions 20 m, sizes 2 m,
// speeds 5 m/s), so that outputs stay finite and of a velocity's size.
// `classes`: the meta's detection_names (none: a checkpoint from before they were recorded).
absl::Status SaveRandomCheckpoint(const std::string& path, learning::InputConfig input,
                                  learning::ModelConfig model, uint64_t seed,
                                  const std::vector<std::string>& classes = {},
                                  double covariance_scale = 1.0);

}  // namespace bevel::refiner::testing

#endif  // BEVEL_LEARNING_REFINER_TEST_REFINER_TESTING_H_
