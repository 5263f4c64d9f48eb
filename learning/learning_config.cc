#include "learning/learning_config.h"

#include <cmath>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "datasets/nuscenes/point_cloud.h"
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
  c->set_max_parameters(c->max_parameters());
  BEVEL_RETURN_IF_ERROR(InRange("ModelConfig.max_parameters",
                                static_cast<double>(c->max_parameters()), 1,
                                static_cast<double>(int64_t{1} << 27)));
  if (FusionWidth(*c) % c->transformer_heads() != 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "ModelConfig.transformer_heads: the fusion width ", FusionWidth(*c),
        " (box_embed_dim + bev_embed_dim + crop_embed_dim of the branches in use) is not a "
        "multiple of ",
        c->transformer_heads()));
  }
  return absl::OkStatus();
}

namespace {

// A stride-2 layer (padding 1, as learning/model.cc's) on n cells gives ceil(n / 2). Refused
// once a layer would start on one cell: it and every later one learn nothing but cost time.
absl::Status CheckHalvings(const char* field, int count, int* cells, const char* grid) {
  for (int i = 0; i < count; ++i) {
    if (*cells <= 1) {
      return absl::InvalidArgumentError(absl::StrCat(field, ": layer ", i + 1, " of ", count,
                                                     " would start on a 1-cell ", grid,
                                                     " grid (each halves it); use fewer"));
    }
    *cells = (*cells + 1) / 2;
  }
  return absl::OkStatus();
}

}  // namespace

nuscenes::PointFileLimit PointFileLimitOf(const InputConfig& c) {
  nuscenes::PointFileLimit limit;
  const int mib =
      c.has_max_point_file_mib() ? c.max_point_file_mib() : nuscenes::kDefaultMaxPointFileMib;
  limit.max_bytes = static_cast<uint64_t>(mib) << 20;
  limit.field = absl::StrCat("InputConfig.max_point_file_mib = ", mib);
  return limit;
}

double ModelValueCount(const ModelConfig& m, const InputConfig& input) {
  const double channels = bev::NumChannels(input.bev());
  const auto batch_norm = [](double c) { return 4 * c + 1; };  // weight, bias, 2 stats, count
  const auto linear = [](double in, double out) { return in * out + out; };
  double n = 0;
  double d_model = m.box_embed_dim();
  if (m.use_bev()) {
    double width = m.bev_stem_channels();
    n += channels * width * 9 + batch_norm(width);
    for (const double out : m.bev_stage_channels()) {
      for (int b = 0; b < m.bev_blocks_per_stage(); ++b) {
        n += width * 9 + batch_norm(width) + width * out + batch_norm(out);
        if (b == 0 || width != out) n += width * out + batch_norm(out);  // the projection
        width = out;
      }
    }
    n += linear(width * m.bev_pool_cells() * m.bev_pool_cells(), m.bev_embed_dim());
    d_model += m.bev_embed_dim();
  }
  if (m.use_crop()) {
    double width = channels;
    for (const double out : m.crop_channels()) {
      n += width * out * 9 + batch_norm(out);
      width = out;
    }
    n += linear(width * m.crop_pool_cells() * m.crop_pool_cells(), m.crop_embed_dim());
    d_model += m.crop_embed_dim();
  }
  n += linear(10, m.box_embed_dim());  // the box features, SPEC.md section 6
  const double d = d_model, f = m.transformer_ffn_dim();
  n += input.num_frames() * d;  // positions
  n += m.transformer_layers() *
       (linear(d, 3 * d) + linear(d, d) + linear(d, f) + linear(f, d) + 2 * 2 * d);
  n += linear(d, m.head_hidden_dim()) + linear(m.head_hidden_dim(), 2);
  if (m.uncertainty()) n += linear(d, m.head_hidden_dim()) + linear(m.head_hidden_dim(), 3);
  return n;
}

absl::Status CheckModelFitsInput(const ModelConfig& model, const InputConfig& input) {
  if (model.use_bev()) {
    int cells = (bev::BevCells(input.bev()) + 1) / 2;  // after the stride-2 stem
    const int stages = model.bev_stage_channels_size();
    BEVEL_RETURN_IF_ERROR(CheckHalvings("ModelConfig.bev_stage_channels", stages, &cells, "BEV"));
  }
  if (model.use_crop()) {
    int cells = input.crop().size_cells();
    BEVEL_RETURN_IF_ERROR(
        CheckHalvings("ModelConfig.crop_channels", model.crop_channels_size(), &cells, "crop"));
  }
  const double values = ModelValueCount(model, input);
  if (values > static_cast<double>(model.max_parameters())) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "ModelConfig.max_parameters: the model this config describes holds %.0f parameters and "
        "buffers, more than max_parameters (%d)",
        values, model.max_parameters()));
  }
  return absl::OkStatus();
}

absl::Status ResolveInputConfig(InputConfig* c) {
  c->set_num_frames(c->num_frames());
  c->set_reference_channel(c->reference_channel());
  BEVEL_RETURN_IF_ERROR(InRange("InputConfig.num_frames", c->num_frames(), 2, 8));
  c->set_min_frames(MinFrames(*c));
  BEVEL_RETURN_IF_ERROR(InRange("InputConfig.min_frames", c->min_frames(), 1, c->num_frames()));
  BEVEL_RETURN_IF_ERROR(
      InRange("InputConfig.num_future_frames", c->num_future_frames(), 0, c->num_frames() - 2));
  BEVEL_RETURN_IF_ERROR(bev::ResolveBevConfig(c->mutable_bev()));
  BEVEL_RETURN_IF_ERROR(bev::ResolveCropConfig(c->mutable_crop()));
  c->set_crop_point_range_m(c->crop_point_range_m());
  if (!c->has_max_point_file_mib()) c->set_max_point_file_mib(nuscenes::kDefaultMaxPointFileMib);
  const double crop_diagonal_m = std::sqrt(2.0) * c->crop().size_cells() * c->crop().cell_size_m();
  const double reach_m = c->bev().extent_m() / 2 + crop_diagonal_m;
  if (!(c->crop_point_range_m() >= reach_m) || !std::isfinite(c->crop_point_range_m())) {
    return absl::InvalidArgumentError(
        absl::StrCat("InputConfig.crop_point_range_m (", c->crop_point_range_m(),
                     ") must be finite and at least bev.extent_m / 2 plus a crop's diagonal (",
                     reach_m, " m): a crop of a target on the BEV grid would miss points"));
  }
  BEVEL_RETURN_IF_ERROR(
      InRange("InputConfig.max_point_file_mib", c->max_point_file_mib(), 1, 1 << 16));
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
  BEVEL_RETURN_IF_ERROR(InRange("TrainConfig.nll_weight", c->nll_weight(), 0, 100));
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
  // A checkpoint from before a field existed holds it unset: its default then.
  ModelConfig saved_model = saved.model();
  FillScalarDefaults(&saved_model);
  BEVEL_RETURN_IF_ERROR(ResolveInputConfig(&saved_input));
  BEVEL_RETURN_IF_ERROR(ResolveTrainConfig(&saved_train));
  using google::protobuf::util::MessageDifferencer;
  return MessageDifferencer::Equals(saved_model, model) &&
         MessageDifferencer::Equals(saved_input, input) &&
         MessageDifferencer::Equals(saved_train, train);
}

bool SameArchitecture(const ModelConfig& a, const ModelConfig& b) {
  ModelConfig a_net = a;
  ModelConfig b_net = b;
  for (ModelConfig* c : {&a_net, &b_net}) {
    c->clear_prior();
    c->clear_max_parameters();
    c->clear_uncertainty();  // the trainer adds or drops the covariance head (trainer.cc)
  }
  return google::protobuf::util::MessageDifferencer::Equals(a_net, b_net);
}

}  // namespace bevel::learning
