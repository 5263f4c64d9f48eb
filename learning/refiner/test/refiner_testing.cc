#include "learning/refiner/test/refiner_testing.h"

#include <torch/torch.h>

#include "base/status_macros.h"
#include "learning/checkpoint.h"
#include "learning/learning_config.h"
#include "learning/model.h"
#include "perception/bev/bev_rasterizer.h"

namespace bevel::refiner::testing {

absl::Status SaveRandomCheckpoint(const std::string& path, learning::InputConfig input,
                                  learning::ModelConfig model, uint64_t seed,
                                  const std::vector<std::string>& classes,
                                  double covariance_scale) {
  BEVEL_RETURN_IF_ERROR(learning::ResolveInputConfig(&input));
  BEVEL_RETURN_IF_ERROR(learning::ResolveModelConfig(&model));
  const int channels = bev::NumChannels(input.bev());
  torch::manual_seed(seed);
  learning::TemporalVelocityPredictor net(model, input.num_frames(), channels);
  learning::CheckpointMeta meta;
  *meta.mutable_model() = model;
  *meta.mutable_input() = input;
  for (const std::string& c : classes) meta.add_detection_names(c);
  meta.set_covariance_scale(covariance_scale);
  learning::Normalization* n = meta.mutable_normalization();
  for (int c = 0; c < channels; ++c) {
    n->mutable_bev()->add_mean(0);
    n->mutable_bev()->add_std(1);
    n->mutable_crop()->add_mean(0);
    n->mutable_crop()->add_std(1);
  }
  // x, y, z, l, w, h, yaw, dt, vx, vy
  for (double s : {20.0, 20.0, 1.0, 2.0, 1.0, 1.0, 1.5, 0.5, 5.0, 5.0}) {
    n->add_box_mean(0);
    n->add_box_std(s);
  }
  for (int d = 0; d < 2; ++d) {
    n->add_target_mean(0);
    n->add_target_std(1);
  }
  return learning::SaveCheckpoint(path, meta, net, nullptr);
}

}  // namespace bevel::refiner::testing
