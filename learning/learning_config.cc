#include "learning/learning_config.h"

#include <cmath>
#include <string>

#include "absl/strings/str_cat.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "estimation/estimators.h"
#include "estimation/lidar_estimators.h"
#include "google/protobuf/util/message_differencer.h"
#include "perception/bev/bev_rasterizer.h"

namespace bevel::learning {
namespace {

absl::Status Positive(const char* field, double value) {
  if (!(value > 0) || !std::isfinite(value)) {
    return absl::InvalidArgumentError(absl::StrCat(field, " must be finite and > 0, got ", value));
  }
  return absl::OkStatus();
}

absl::Status InRange(const char* field, double value, double lo, double hi) {
  if (!(value >= lo && value <= hi)) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, " must be in [", lo, ", ", hi, "], got ", value));
  }
  return absl::OkStatus();
}

}  // namespace

int FusionWidth(const ModelConfig& config) {
  return config.box_embed_dim() + (config.use_bev() ? config.bev_embed_dim() : 0) +
         (config.use_crop() ? config.crop_embed_dim() : 0);
}

absl::Status ResolveModelConfig(ModelConfig* c) {
  if (c->bev_stage_channels_size() == 0) {
    for (int w : {64, 128, 256, 384}) c->add_bev_stage_channels(w);
  }
  if (c->crop_channels_size() == 0) {
    for (int w : {32, 64, 128}) c->add_crop_channels(w);
  }
  FillScalarDefaults(c);
  for (int w : c->bev_stage_channels())
    BEVEL_RETURN_IF_ERROR(Positive("ModelConfig.bev_stage_channels", w));
  for (int w : c->crop_channels()) BEVEL_RETURN_IF_ERROR(Positive("ModelConfig.crop_channels", w));
  BEVEL_RETURN_IF_ERROR(Positive("ModelConfig.bev_stem_channels", c->bev_stem_channels()));
  BEVEL_RETURN_IF_ERROR(Positive("ModelConfig.bev_blocks_per_stage", c->bev_blocks_per_stage()));
  BEVEL_RETURN_IF_ERROR(Positive("ModelConfig.bev_pool_cells", c->bev_pool_cells()));
  BEVEL_RETURN_IF_ERROR(Positive("ModelConfig.bev_embed_dim", c->bev_embed_dim()));
  BEVEL_RETURN_IF_ERROR(Positive("ModelConfig.crop_pool_cells", c->crop_pool_cells()));
  BEVEL_RETURN_IF_ERROR(Positive("ModelConfig.crop_embed_dim", c->crop_embed_dim()));
  BEVEL_RETURN_IF_ERROR(Positive("ModelConfig.box_embed_dim", c->box_embed_dim()));
  BEVEL_RETURN_IF_ERROR(Positive("ModelConfig.transformer_layers", c->transformer_layers()));
  BEVEL_RETURN_IF_ERROR(Positive("ModelConfig.transformer_heads", c->transformer_heads()));
  BEVEL_RETURN_IF_ERROR(Positive("ModelConfig.transformer_ffn_dim", c->transformer_ffn_dim()));
  BEVEL_RETURN_IF_ERROR(Positive("ModelConfig.head_hidden_dim", c->head_hidden_dim()));
  BEVEL_RETURN_IF_ERROR(
      InRange("ModelConfig.transformer_dropout", c->transformer_dropout(), 0, 0.9));
  BEVEL_RETURN_IF_ERROR(InRange("ModelConfig.head_dropout", c->head_dropout(), 0, 0.9));
  if (FusionWidth(*c) % c->transformer_heads() != 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "ModelConfig.transformer_heads: the fusion width ", FusionWidth(*c),
        " (box_embed_dim + bev_embed_dim + crop_embed_dim of the branches in use) is not a "
        "multiple of ",
        c->transformer_heads()));
  }
  return absl::OkStatus();
}

absl::Status ResolveInputConfig(InputConfig* c) {
  c->set_num_frames(c->num_frames());
  c->set_reference_channel(c->reference_channel());
  BEVEL_RETURN_IF_ERROR(InRange("InputConfig.num_frames", c->num_frames(), 2, 8));
  c->set_min_frames(MinFrames(*c));
  BEVEL_RETURN_IF_ERROR(InRange("InputConfig.min_frames", c->min_frames(), 1, c->num_frames()));
  BEVEL_RETURN_IF_ERROR(bev::ResolveBevConfig(c->mutable_bev()));
  BEVEL_RETURN_IF_ERROR(bev::ResolveCropConfig(c->mutable_crop()));
  if (c->has_lidar()) {
    BEVEL_RETURN_IF_ERROR(estimation::ResolveLidarEstimatorConfig(c->mutable_lidar()));
  }
  return estimation::ResolveEstimatorConfig(c->mutable_estimators());
}

int MinFrames(const InputConfig& c) { return c.min_frames() > 0 ? c.min_frames() : c.num_frames(); }

absl::Status ResolveTrainConfig(TrainConfig* c) {
  FillScalarDefaults(c);
  BEVEL_RETURN_IF_ERROR(Positive("TrainConfig.epochs", c->epochs()));
  BEVEL_RETURN_IF_ERROR(Positive("TrainConfig.batch_size", c->batch_size()));
  BEVEL_RETURN_IF_ERROR(Positive("TrainConfig.accumulation_steps", c->accumulation_steps()));
  BEVEL_RETURN_IF_ERROR(Positive("TrainConfig.learning_rate", c->learning_rate()));
  // AdamW's step is about learning_rate per parameter: beyond 1 no run converges.
  BEVEL_RETURN_IF_ERROR(InRange("TrainConfig.learning_rate", c->learning_rate(), 0, 1));
  BEVEL_RETURN_IF_ERROR(
      InRange("TrainConfig.min_learning_rate", c->min_learning_rate(), 0, c->learning_rate()));
  BEVEL_RETURN_IF_ERROR(InRange("TrainConfig.weight_decay", c->weight_decay(), 0, 1));
  BEVEL_RETURN_IF_ERROR(Positive("TrainConfig.grad_clip_norm", c->grad_clip_norm()));
  BEVEL_RETURN_IF_ERROR(Positive("TrainConfig.huber_delta", c->huber_delta()));
  BEVEL_RETURN_IF_ERROR(InRange("TrainConfig.data_threads", c->data_threads(), 0, 64));
  BEVEL_RETURN_IF_ERROR(InRange("TrainConfig.intra_op_threads", c->intra_op_threads(), 0, 1024));
  if (c->device() != "auto" && c->device() != "cpu" && c->device() != "cuda") {
    return absl::InvalidArgumentError(absl::StrCat(
        "TrainConfig.device must be \"auto\", \"cpu\" or \"cuda\", got \"", c->device(), "\""));
  }
  for (const std::string& name : c->freeze()) {
    if (name != "bev_encoder" && name != "crop_encoder" && name != "box_encoder" &&
        name != "temporal" && name != "head") {
      return absl::InvalidArgumentError(
          absl::StrCat("TrainConfig.freeze: unknown submodule \"", name,
                       "\" (bev_encoder, crop_encoder, box_encoder, temporal, head)"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<bool> SameConfigs(const CheckpointMeta& saved, const InputConfig& input,
                                 const ModelConfig& model, const TrainConfig& train) {
  InputConfig saved_input = saved.input();
  TrainConfig saved_train = saved.train();
  BEVEL_RETURN_IF_ERROR(ResolveInputConfig(&saved_input));
  BEVEL_RETURN_IF_ERROR(ResolveTrainConfig(&saved_train));
  using google::protobuf::util::MessageDifferencer;
  return MessageDifferencer::Equals(saved.model(), model) &&
         MessageDifferencer::Equals(saved_input, input) &&
         MessageDifferencer::Equals(saved_train, train);
}

}  // namespace bevel::learning
