// A model config small enough for tests to train in seconds, shared by learning's tests.
#ifndef BEVEL_LEARNING_TEST_SMALL_MODEL_H_
#define BEVEL_LEARNING_TEST_SMALL_MODEL_H_

#include "learning/learning.pb.h"

namespace bevel::learning {

// Widths of 8-32, resolved; fails the calling test if it cannot be resolved.
ModelConfig SmallModel();

}  // namespace bevel::learning

#endif  // BEVEL_LEARNING_TEST_SMALL_MODEL_H_
