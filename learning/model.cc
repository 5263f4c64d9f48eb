#include "learning/model.h"

#include <stdexcept>

#include "learning/learning_config.h"

namespace bevel::learning {
namespace {

namespace nn = torch::nn;

nn::Conv2d Conv(int in, int out, int kernel, int stride, int groups = 1) {
  return nn::Conv2d(nn::Conv2dOptions(in, out, kernel)
                        .stride(stride)
                        .padding(kernel / 2)
                        .groups(groups)
                        .bias(false));
}

}  // namespace

ModelInputs ModelInputs::to(const torch::Device& device) const {
  ModelInputs out;
  if (bev.defined()) out.bev = bev.to(device);
  if (bev_index.defined()) out.bev_index = bev_index.to(device);
  if (crops.defined()) out.crops = crops.to(device);
  out.boxes = boxes.to(device);
  if (padding.defined()) out.padding = padding.to(device);
  return out;
}

SeparableBlockImpl::SeparableBlockImpl(int in_channels, int out_channels, int stride) {
  depthwise_ = register_module("depthwise", Conv(in_channels, in_channels, 3, stride,
                                                 /*groups=*/in_channels));
  bn_depthwise_ = register_module("bn_depthwise", nn::BatchNorm2d(in_channels));
  pointwise_ = register_module("pointwise", Conv(in_channels, out_channels, 1, 1));
  bn_pointwise_ = register_module("bn_pointwise", nn::BatchNorm2d(out_channels));
  if (stride != 1 || in_channels != out_channels) {
    project_ = register_module("project", Conv(in_channels, out_channels, 1, stride));
    bn_project_ = register_module("bn_project", nn::BatchNorm2d(out_channels));
  }
}

torch::Tensor SeparableBlockImpl::forward(const torch::Tensor& x) {
  torch::Tensor y = torch::relu(bn_depthwise_(depthwise_(x)));
  y = bn_pointwise_(pointwise_(y));
  torch::Tensor skip = project_ ? bn_project_(project_(x)) : x;
  return torch::relu(y + skip);
}

BevEncoderImpl::BevEncoderImpl(const ModelConfig& config, int channels) {
  nn::Sequential features;
  features->push_back(Conv(channels, config.bev_stem_channels(), 3, 2));
  features->push_back(nn::BatchNorm2d(config.bev_stem_channels()));
  features->push_back(nn::ReLU());
  int width = config.bev_stem_channels();
  for (int out : config.bev_stage_channels()) {
    for (int b = 0; b < config.bev_blocks_per_stage(); ++b) {
      features->push_back(SeparableBlock(width, out, b == 0 ? 2 : 1));
      width = out;
    }
  }
  const int pool = config.bev_pool_cells();
  features->push_back(nn::AdaptiveAvgPool2d(nn::AdaptiveAvgPool2dOptions({pool, pool})));
  features->push_back(nn::Flatten());
  features_ = register_module("features", features);
  embed_ = register_module("embed", nn::Linear(width * pool * pool, config.bev_embed_dim()));
}

torch::Tensor BevEncoderImpl::forward(const torch::Tensor& bev) {
  return torch::relu(embed_(features_->forward(bev)));
}

CropEncoderImpl::CropEncoderImpl(const ModelConfig& config, int channels) {
  nn::Sequential features;
  int width = channels;
  for (int out : config.crop_channels()) {
    features->push_back(Conv(width, out, 3, 2));
    features->push_back(nn::BatchNorm2d(out));
    features->push_back(nn::ReLU());
    width = out;
  }
  const int pool = config.crop_pool_cells();
  features->push_back(nn::AdaptiveAvgPool2d(nn::AdaptiveAvgPool2dOptions({pool, pool})));
  features->push_back(nn::Flatten());
  features_ = register_module("features", features);
  embed_ = register_module("embed", nn::Linear(width * pool * pool, config.crop_embed_dim()));
}

torch::Tensor CropEncoderImpl::forward(const torch::Tensor& crops) {
  return torch::relu(embed_(features_->forward(crops)));
}

TemporalEncoderImpl::TemporalEncoderImpl(const ModelConfig& config, int num_frames, int d_model) {
  positions_ = register_parameter("positions", torch::randn({1, num_frames, d_model}));
  nn::TransformerEncoderLayer layer(
      nn::TransformerEncoderLayerOptions(d_model, config.transformer_heads())
          .dim_feedforward(config.transformer_ffn_dim())
          .dropout(config.transformer_dropout()));
  encoder_ = register_module("encoder", nn::TransformerEncoder(nn::TransformerEncoderOptions(
                                            layer, config.transformer_layers())));
}

torch::Tensor TemporalEncoderImpl::forward(const torch::Tensor& frames,
                                           const torch::Tensor& padding) {
  // LibTorch's encoder takes (T, B, D).
  torch::Tensor x = (frames + positions_).transpose(0, 1);
  if (!padding.defined()) return encoder_->forward(x).mean(0);
  const torch::Tensor y = encoder_->forward(x, /*src_mask=*/{}, /*src_key_padding_mask=*/padding);
  // T x B x 1 weights of the window's own frames.
  const torch::Tensor keep = padding.logical_not().transpose(0, 1).unsqueeze(2).to(y.dtype());
  return (y * keep).sum(0) / keep.sum(0).clamp_min(1.0);
}

TemporalVelocityPredictorImpl::TemporalVelocityPredictorImpl(const ModelConfig& config,
                                                             int num_frames, int channels)
    : config_(config), num_frames_(num_frames) {
  int d_model = config.box_embed_dim();
  if (config.use_bev()) {
    bev_encoder_ = register_module("bev_encoder", BevEncoder(config, channels));
    d_model += config.bev_embed_dim();
  }
  if (config.use_crop()) {
    crop_encoder_ = register_module("crop_encoder", CropEncoder(config, channels));
    d_model += config.crop_embed_dim();
  }
  box_encoder_ = register_module("box_encoder", nn::Linear(kBoxFeatures, config.box_embed_dim()));
  temporal_ = register_module("temporal", TemporalEncoder(config, num_frames, d_model));
  head_ = register_module("head", nn::Sequential(nn::Linear(d_model, config.head_hidden_dim()),
                                                 nn::ReLU(), nn::Dropout(config.head_dropout()),
                                                 nn::Linear(config.head_hidden_dim(), 2)));
  if (config.uncertainty()) {
    // Registered after every other module: a checkpoint's tensors before it keep their order.
    uncertainty_head_ = register_module(
        "uncertainty", nn::Sequential(nn::Linear(d_model, config.head_hidden_dim()), nn::ReLU(),
                                      nn::Linear(config.head_hidden_dim(), 3)));
  }
}

torch::Tensor TemporalVelocityPredictorImpl::EncodeBev(const torch::Tensor& bev) {
  return bev_encoder_->forward(bev);
}

torch::Tensor TemporalVelocityPredictorImpl::forward(const ModelInputs& inputs) {
  torch::Tensor bev_embeddings;
  if (config_.use_bev()) {
    const int64_t batch = inputs.bev_index.size(0);
    bev_embeddings = EncodeBev(inputs.bev)
                         .index_select(0, inputs.bev_index.reshape({-1}))
                         .reshape({batch, num_frames_, -1});
  }
  return ForwardFromBevEmbeddings(bev_embeddings, inputs);
}

torch::Tensor TemporalVelocityPredictorImpl::ForwardFromBevEmbeddings(
    const torch::Tensor& bev_embeddings, const ModelInputs& inputs) {
  const int64_t batch = inputs.boxes.size(0);
  torch::Tensor crop_embeddings;
  if (config_.use_crop()) {
    crop_embeddings = EncodeCrops(inputs.crops.flatten(0, 1)).reshape({batch, num_frames_, -1});
  }
  return ForwardFromEmbeddings(bev_embeddings, crop_embeddings, inputs);
}

torch::Tensor TemporalVelocityPredictorImpl::EncodeCrops(const torch::Tensor& crops) {
  return crop_encoder_->forward(crops);
}

torch::Tensor TemporalVelocityPredictorImpl::ForwardFromEmbeddings(
    const torch::Tensor& bev_embeddings, const torch::Tensor& crop_embeddings,
    const ModelInputs& inputs) {
  std::vector<torch::Tensor> parts;
  if (config_.use_bev()) parts.push_back(bev_embeddings);
  if (config_.use_crop()) parts.push_back(crop_embeddings);
  parts.push_back(box_encoder_(inputs.boxes));
  const torch::Tensor pooled = temporal_->forward(torch::cat(parts, /*dim=*/2), inputs.padding);
  const torch::Tensor velocity = head_->forward(pooled);
  if (!config_.uncertainty()) return velocity;
  return torch::cat({velocity, uncertainty_head_->forward(pooled)}, /*dim=*/1);
}

void TemporalVelocityPredictorImpl::Freeze(const std::vector<std::string>& names) {
  for (const std::string& name : names) {
    std::shared_ptr<nn::Module> child;
    for (const auto& item : named_children()) {
      if (item.key() == name) child = item.value();
    }
    if (child == nullptr) throw std::invalid_argument("no submodule named " + name);
    for (torch::Tensor& p : child->parameters()) p.set_requires_grad(false);
    frozen_.insert(name);
  }
  SetTraining(is_training());
}

void TemporalVelocityPredictorImpl::SetTraining(bool on) {
  train(on);
  for (const auto& item : named_children()) {
    if (frozen_.count(item.key())) item.value()->eval();
  }
}

torch::Tensor GaussianNll(const torch::Tensor& output, const torch::Tensor& target) {
  const torch::Tensor out = output.to(torch::kFloat32);
  const torch::Tensor r = target.to(torch::kFloat32) - out.slice(1, 0, 2).detach();
  const torch::Tensor log_l11 = out.select(1, 2).clamp(kMinLogScale, kMaxLogScale);
  const torch::Tensor log_l22 = out.select(1, 3).clamp(kMinLogScale, kMaxLogScale);
  // L^-1 r by forward substitution; |Sigma|^(1/2) = l11 l22.
  const torch::Tensor z1 = r.select(1, 0) * torch::exp(-log_l11);
  const torch::Tensor z2 = (r.select(1, 1) - out.select(1, 4) * z1) * torch::exp(-log_l22);
  return (0.5 * (z1 * z1 + z2 * z2) + log_l11 + log_l22).mean();
}

int64_t CountParameters(torch::nn::Module& module) {
  int64_t n = 0;
  for (const torch::Tensor& p : module.parameters()) n += p.numel();
  return n;
}

}  // namespace bevel::learning
