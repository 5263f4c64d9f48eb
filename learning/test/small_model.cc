#include "learning/test/small_model.h"

#include "base/status_matchers.h"
#include "base/textproto.h"
#include "gtest/gtest.h"
#include "learning/learning_config.h"

namespace bevel::learning {

ModelConfig SmallModel() {
  ModelConfig m;
  EXPECT_OK(ParseTextProto(R"pb(
                             bev_stem_channels: 8
                             bev_stage_channels: [ 8, 16 ]
                             bev_blocks_per_stage: 1
                             bev_pool_cells: 2
                             bev_embed_dim: 16
                             crop_channels: [ 8, 16 ]
                             crop_pool_cells: 2
                             crop_embed_dim: 16
                             box_embed_dim: 16
                             transformer_ffn_dim: 32
                             head_hidden_dim: 32
                           )pb",
                           "small model", &m));
  EXPECT_OK(ResolveModelConfig(&m));
  return m;
}

}  // namespace bevel::learning
