#include "learning/predictor.h"

#include <torch/torch.h>

#include <algorithm>

#include "base/parallel.h"
#include "base/status_macros.h"
#include "learning/batch.h"
#include "learning/checkpoint.h"
#include "learning/model.h"

namespace bevel::learning {

struct Predictor::Impl {
  CheckpointMeta meta;
  TemporalVelocityPredictor model{nullptr};
};

Predictor::Predictor(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Predictor::~Predictor() = default;

void Predictor::SetIntraOpThreads(int threads) { torch::set_num_threads(std::max(1, threads)); }

absl::StatusOr<std::unique_ptr<Predictor>> Predictor::Load(const std::string& checkpoint_path) {
  auto impl = std::make_unique<Impl>();
  auto model = LoadCheckpoint(checkpoint_path, &impl->meta);
  if (!model.ok()) return model.status();
  impl->model = *std::move(model);
  impl->model->SetTraining(false);
  return std::unique_ptr<Predictor>(new Predictor(std::move(impl)));
}

const CheckpointMeta& Predictor::meta() const { return impl_->meta; }

absl::StatusOr<std::unique_ptr<WindowDataset>> Predictor::BuildDataset(
    const nuscenes::NuScenes& nusc, const std::vector<const nuscenes::Window*>& windows,
    int num_threads, const ProgressFn& progress) const {
  return Normalized(WindowDataset::Build(nusc, windows, impl_->meta.input(), impl_->meta.model(),
                                         num_threads, progress));
}

absl::StatusOr<std::unique_ptr<WindowDataset>> Predictor::BuildDataset(
    const nuscenes::NuScenes& nusc, const std::vector<estimation::WindowTracks>& windows,
    int num_threads, const ProgressFn& progress) const {
  return Normalized(WindowDataset::Build(nusc, windows, impl_->meta.input(), impl_->meta.model(),
                                         num_threads, progress));
}

absl::StatusOr<std::unique_ptr<WindowDataset>> Predictor::Normalized(
    absl::StatusOr<std::unique_ptr<WindowDataset>> data) const {
  if (!data.ok()) return data.status();
  absl::Status s = (*data)->SetNormalization(impl_->meta.normalization());
  if (!s.ok()) return s;
  return data;
}

absl::StatusOr<std::vector<Eigen::Vector2d>> Predictor::Run(
    const WindowDataset& data,
    const std::function<std::vector<Sample>(const std::vector<size_t>&)>& make, int batch_size,
    std::vector<Eigen::Matrix2d>* covariances) const {
  torch::NoGradGuard no_grad;
  impl_->model->SetTraining(false);
  std::vector<Eigen::Vector2d> out(data.size());
  const ModelConfig& model = impl_->meta.model();
  const int width = OutputWidth(model);
  if (covariances != nullptr) {
    covariances->assign(data.size(), Eigen::Matrix2d::Constant(std::nan("")));
  }
  for (size_t begin = 0; begin < data.size(); begin += batch_size) {
    std::vector<size_t> indices;
    for (size_t i = begin; i < std::min(data.size(), begin + batch_size); ++i) indices.push_back(i);
    const std::vector<Sample> samples = make(indices);
    BEVEL_ASSIGN_OR_RETURN(const Batch batch, Collate(data, impl_->meta.model(), samples));
    const torch::Tensor y = impl_->model->forward(batch.inputs).contiguous();
    const float* values = y.data_ptr<float>();
    for (size_t j = 0; j < samples.size(); ++j) {
      out[begin + j] = data.Decode(values + width * j, samples[j]);
      if (covariances != nullptr && model.uncertainty()) {
        (*covariances)[begin + j] = DecodeCovariance(
            impl_->meta.normalization(), values + width * j + 2, impl_->meta.covariance_scale());
      }
    }
  }
  return out;
}

absl::StatusOr<std::vector<Eigen::Vector2d>> Predictor::Predict(
    const WindowDataset& data, const estimation::NoiseConfig& noise, int batch_size,
    std::vector<Eigen::Matrix2d>* covariances) const {
  const estimation::BoxNoise box_noise(noise);
  return Run(
      data,
      [&](const std::vector<size_t>& indices) {
        return MakeSamples(data, indices, box_noise, HardwareThreads());
      },
      batch_size, covariances);
}

absl::StatusOr<std::vector<Eigen::Vector2d>> Predictor::PredictTracks(
    const WindowDataset& data, const std::vector<estimation::Track>& tracks, int batch_size,
    std::vector<Eigen::Matrix2d>* covariances) const {
  return Run(
      data,
      [&](const std::vector<size_t>& indices) {
        return MakeSamplesFromTracks(data, indices, tracks, HardwareThreads());
      },
      batch_size, covariances);
}

}  // namespace bevel::learning
