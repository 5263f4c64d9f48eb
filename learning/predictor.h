// Inference from a checkpoint alone: the checkpoint's input config says how to build the
// dataset, its normalization is applied, and the model's output is decoded to a velocity.
//
//   auto predictor = Predictor::Load("runs/demo/checkpoint.pt");
//   auto data = (*predictor)->BuildDataset(nusc, windows, threads);
//   auto velocities = (*predictor)->Predict(**data, noise_config);
#ifndef BEVEL_LEARNING_PREDICTOR_H_
#define BEVEL_LEARNING_PREDICTOR_H_

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "learning/learning.pb.h"
#include "learning/window_dataset.h"

namespace bevel::learning {

class Predictor {
 public:
  static absl::StatusOr<std::unique_ptr<Predictor>> Load(const std::string& checkpoint_path);
  // LibTorch's process-wide intra-op thread count (at least 1): the numbers can depend on it
  // (docs/reproducibility.md), so a tool pins it as the online refiner does.
  static void SetIntraOpThreads(int threads);
  ~Predictor();

  const CheckpointMeta& meta() const;
  // Windows as this model's inputs, normalized with its training statistics.
  absl::StatusOr<std::unique_ptr<WindowDataset>> BuildDataset(
      const nuscenes::NuScenes& nusc, const std::vector<const nuscenes::Window*>& windows,
      int num_threads, const ProgressFn& progress = nullptr) const;
  // The same over a run's resolved windows (their truth tracks as they are).
  absl::StatusOr<std::unique_ptr<WindowDataset>> BuildDataset(
      const nuscenes::NuScenes& nusc, const std::vector<estimation::WindowTracks>& windows,
      int num_threads, const ProgressFn& progress = nullptr) const;
  // The velocity of every window, final ego frame, m/s, under the noise drawn for its id.
  // `covariances`, when given, gets each velocity's covariance, (m/s)^2, from a model with the
  // covariance head (ModelConfig.uncertainty); NaN from one without.
  absl::StatusOr<std::vector<Eigen::Vector2d>> Predict(
      const WindowDataset& data, const estimation::NoiseConfig& noise, int batch_size = 32,
      std::vector<Eigen::Matrix2d>* covariances = nullptr) const;
  // The same with given input boxes per window (a detector's), index-aligned with `data`.
  absl::StatusOr<std::vector<Eigen::Vector2d>> PredictTracks(
      const WindowDataset& data, const std::vector<estimation::Track>& tracks, int batch_size = 32,
      std::vector<Eigen::Matrix2d>* covariances = nullptr) const;

 private:
  struct Impl;
  explicit Predictor(std::unique_ptr<Impl> impl);
  absl::StatusOr<std::unique_ptr<WindowDataset>> Normalized(
      absl::StatusOr<std::unique_ptr<WindowDataset>> data) const;
  absl::StatusOr<std::vector<Eigen::Vector2d>> Run(
      const WindowDataset& data,
      const std::function<std::vector<Sample>(const std::vector<size_t>&)>& make, int batch_size,
      std::vector<Eigen::Matrix2d>* covariances) const;
  std::unique_ptr<Impl> impl_;
};

}  // namespace bevel::learning

#endif  // BEVEL_LEARNING_PREDICTOR_H_
