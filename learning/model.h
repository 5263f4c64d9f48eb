// The TemporalVelocityPredictor of SPEC.md section 9: per frame, a full-BEV embedding, a
// target-crop embedding and a box embedding are concatenated; a Transformer encoder mixes
// the T frames; a head maps the time-mean to the (normalized) velocity residual.
//
// LibTorch header: include it only from learning/ .cc files and tests (about 20 s of
// compile time per translation unit).
//
//   ModelConfig config;  // resolved, see ResolveModelConfig
//   TemporalVelocityPredictor model(config, /*num_frames=*/4, /*channels=*/22);
//   torch::Tensor out = model->forward(inputs);  // B x 2
#ifndef BEVEL_LEARNING_MODEL_H_
#define BEVEL_LEARNING_MODEL_H_

#include <set>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "learning/learning.pb.h"

namespace bevel::learning {

inline constexpr int kBoxFeatures = 10;

// A batch of windows. Keyframes shared by several windows appear once in `bev`: the full-BEV
// encoder runs once per keyframe, and `bev_index` gathers its embedding for every frame.
struct ModelInputs {
  torch::Tensor bev;        // K x C x H x W (undefined when the model has no BEV branch)
  torch::Tensor bev_index;  // B x T, int64 rows of `bev`
  torch::Tensor crops;      // B x T x C x S x S (undefined without the crop branch)
  torch::Tensor boxes;      // B x T x 10
  // B x T bool, true at the padding frames of windows shorter than T (Sample.valid_frames);
  // undefined when every window is whole.
  torch::Tensor padding;
  ModelInputs to(const torch::Device& device) const;
};

// Depthwise 3x3 + BatchNorm + ReLU, pointwise 1x1 + BatchNorm, plus a skip (a strided 1x1
// projection when the shape changes), then ReLU.
class SeparableBlockImpl : public torch::nn::Module {
 public:
  SeparableBlockImpl(int in_channels, int out_channels, int stride);
  torch::Tensor forward(const torch::Tensor& x);

 private:
  torch::nn::Conv2d depthwise_{nullptr}, pointwise_{nullptr}, project_{nullptr};
  torch::nn::BatchNorm2d bn_depthwise_{nullptr}, bn_pointwise_{nullptr}, bn_project_{nullptr};
};
TORCH_MODULE(SeparableBlock);

class BevEncoderImpl : public torch::nn::Module {
 public:
  BevEncoderImpl(const ModelConfig& config, int channels);
  torch::Tensor forward(const torch::Tensor& bev);  // K x C x H x W -> K x bev_embed_dim

 private:
  torch::nn::Sequential features_{nullptr};
  torch::nn::Linear embed_{nullptr};
};
TORCH_MODULE(BevEncoder);

class CropEncoderImpl : public torch::nn::Module {
 public:
  CropEncoderImpl(const ModelConfig& config, int channels);
  torch::Tensor forward(const torch::Tensor& crops);  // N x C x S x S -> N x crop_embed_dim

 private:
  torch::nn::Sequential features_{nullptr};
  torch::nn::Linear embed_{nullptr};
};
TORCH_MODULE(CropEncoder);

class TemporalEncoderImpl : public torch::nn::Module {
 public:
  TemporalEncoderImpl(const ModelConfig& config, int num_frames, int d_model);
  // B x T x D -> B x D: the mean over the frames that are not padding (`padding` B x T bool,
  // true at padding; undefined: none), which no frame attends to either.
  torch::Tensor forward(const torch::Tensor& frames, const torch::Tensor& padding = {});

 private:
  torch::Tensor positions_;  // 1 x T x D, learned
  torch::nn::TransformerEncoder encoder_{nullptr};
};
TORCH_MODULE(TemporalEncoder);

class TemporalVelocityPredictorImpl : public torch::nn::Module {
 public:
  TemporalVelocityPredictorImpl(const ModelConfig& config, int num_frames, int channels);

  // B x OutputWidth(config): the normalized velocity (residual), then with
  // ModelConfig.uncertainty the covariance's Cholesky parameters (see GaussianNll).
  torch::Tensor forward(const ModelInputs& inputs);
  // The full-BEV embedding of K keyframes, for callers that cache it per keyframe.
  torch::Tensor EncodeBev(const torch::Tensor& bev);
  // forward() given each frame's BEV embedding (B x T x E) instead of the keyframes.
  torch::Tensor ForwardFromBevEmbeddings(const torch::Tensor& bev_embeddings,
                                         const ModelInputs& inputs);
  // The crop embedding of N crops (N x C x S x S -> N x crop_embed_dim), for callers that keep
  // a frame's embedding while the frame stays in a track's window.
  torch::Tensor EncodeCrops(const torch::Tensor& crops);
  // forward() given each frame's BEV and crop embeddings (B x T x E each; undefined for a
  // branch the model lacks); inputs.crops is not read.
  torch::Tensor ForwardFromEmbeddings(const torch::Tensor& bev_embeddings,
                                      const torch::Tensor& crop_embeddings,
                                      const ModelInputs& inputs);

  // Freezes named submodules (bev_encoder, crop_encoder, box_encoder, temporal, head): no
  // gradients, and their BatchNorm statistics stay fixed in train mode.
  void Freeze(const std::vector<std::string>& names);
  // train(on), keeping frozen submodules in eval mode.
  void SetTraining(bool on);

 private:
  ModelConfig config_;
  int num_frames_;
  std::set<std::string> frozen_;
  BevEncoder bev_encoder_{nullptr};
  CropEncoder crop_encoder_{nullptr};
  torch::nn::Linear box_encoder_{nullptr};
  TemporalEncoder temporal_{nullptr};
  torch::nn::Sequential head_{nullptr};
  torch::nn::Sequential uncertainty_head_{nullptr};  // with ModelConfig.uncertainty only
};
TORCH_MODULE(TemporalVelocityPredictor);

// The model's output columns: 2, or 5 with the covariance head.
inline int OutputWidth(const ModelConfig& config) { return config.uncertainty() ? 5 : 2; }

// The mean Gaussian negative log-likelihood (less log 2 pi) of `target` (B x 2) under the
// output's covariance (columns 2-4 of B x 5: log l11, log l22, l21 of the Cholesky factor L,
// Sigma = L L^T, each log clamped to [kMinLogScale, kMaxLogScale]) about the output's velocity
// (columns 0-1), detached: only the covariance learns from it.
torch::Tensor GaussianNll(const torch::Tensor& output, const torch::Tensor& target);

int64_t CountParameters(torch::nn::Module& module);

}  // namespace bevel::learning

#endif  // BEVEL_LEARNING_MODEL_H_
