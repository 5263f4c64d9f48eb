#include "learning/trainer.h"

#include <unistd.h>

#include <ATen/autocast_mode.h>
#include <torch/torch.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "google/protobuf/util/message_differencer.h"
#include "learning/batch.h"
#include "learning/checkpoint.h"
#include "learning/model.h"
#include "tools/base/file.h"
#include "tools/base/parallel.h"
#include "tools/base/status_macros.h"

namespace bevel::learning {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

torch::Device ResolveDevice(const TrainConfig& config) {
  if (config.device() == "cuda" || (config.device() == "auto" && torch::cuda::is_available())) {
    return torch::Device(torch::kCUDA);
  }
  return torch::Device(torch::kCPU);
}

bool UseBf16(const TrainConfig& config, const torch::Device& device) {
  switch (config.precision()) {
    case TrainConfig::BFLOAT16:
      return true;
    case TrainConfig::FLOAT32:
      return false;
    default:
      return device.is_cuda();  // CPU bf16 is slower than float32 on CPUs without AMX
  }
}

// bf16 autocast for the forward pass, on the device's autocast.
class AutocastScope {
 public:
  AutocastScope(bool on, const torch::Device& device) : on_(on), cuda_(device.is_cuda()) {
    if (!on_) return;
    if (cuda_) {
      at::autocast::set_autocast_gpu_dtype(at::kBFloat16);
      at::autocast::set_enabled(true);
    } else {
      at::autocast::set_autocast_cpu_dtype(at::kBFloat16);
      at::autocast::set_cpu_enabled(true);
    }
  }
  ~AutocastScope() {
    if (!on_) return;
    if (cuda_) {
      at::autocast::set_enabled(false);
    } else {
      at::autocast::set_cpu_enabled(false);
    }
    at::autocast::clear_cache();
  }

 private:
  bool on_, cuda_;
};

// Builds the batches of an epoch ahead of the model, in order, on `threads` threads (one
// rasterizer each; none: on the training thread).
class Prefetcher {
 public:
  Prefetcher(const WindowDataset& data, std::vector<std::vector<size_t>> batches,
             const estimation::BoxNoise& noise, const std::vector<estimation::Track>* tracks,
             int threads)
      : data_(data), batches_(std::move(batches)), noise_(noise), tracks_(tracks) {
    const bev::BevConfig grid = data.crop_grid();
    for (int t = 0; t < std::max(1, threads); ++t) {
      rasterizers_.push_back(std::make_unique<bev::BevRasterizer>(grid));
    }
    map_ = std::make_unique<OrderedParallelMap<std::vector<Sample>>>(
        batches_.size(), threads, kDepth, [this](size_t b, int worker) { return Build(b, worker); });
  }

  std::vector<Sample> Next() { return map_->Next(); }

 private:
  static constexpr size_t kDepth = 4;

  std::vector<Sample> Build(size_t b, int worker) {
    std::vector<Sample> out;
    out.reserve(batches_[b].size());
    for (size_t i : batches_[b]) {
      out.push_back(tracks_ != nullptr
                        ? data_.MakeSampleFromTrack(i, (*tracks_)[i], rasterizers_[worker].get())
                        : data_.MakeSample(i, noise_, rasterizers_[worker].get()));
    }
    return out;
  }

  const WindowDataset& data_;
  std::vector<std::vector<size_t>> batches_;
  const estimation::BoxNoise& noise_;
  const std::vector<estimation::Track>* tracks_;
  std::vector<std::unique_ptr<bev::BevRasterizer>> rasterizers_;
  // Last: its workers stop before the members they use go.
  std::unique_ptr<OrderedParallelMap<std::vector<Sample>>> map_;
};

torch::Tensor Loss(const torch::Tensor& out, const torch::Tensor& target, double delta) {
  return torch::nn::functional::huber_loss(
      out.to(torch::kFloat32), target, torch::nn::functional::HuberLossFuncOptions().delta(delta));
}

std::string FormatDuration(double s) {
  const int total = static_cast<int>(std::lround(std::max(0.0, s)));
  return total >= 60 ? absl::StrFormat("%dm%02ds", total / 60, total % 60)
                     : absl::StrFormat("%ds", total);
}

// Validation samples are made again each epoch, 64 at a time: the evaluation draw is fixed,
// so they are the same every time, and a big split's crops never all sit in memory.
absl::StatusOr<double> ValidationLoss(TemporalVelocityPredictor& model, const WindowDataset& val,
                                      const TrainSetup& setup, const ModelConfig& model_config,
                                      const torch::Device& device, bool bf16, double delta) {
  torch::NoGradGuard no_grad;
  model->SetTraining(false);
  const estimation::BoxNoise noise(setup.val_noise);
  double sum = 0;
  const size_t chunk = 64;
  for (size_t begin = 0; begin < val.size(); begin += chunk) {
    std::vector<size_t> part;
    for (size_t i = begin; i < std::min(val.size(), begin + chunk); ++i) part.push_back(i);
    const std::vector<Sample> samples =
        setup.val_tracks != nullptr
            ? MakeSamplesFromTracks(val, part, *setup.val_tracks, HardwareThreads())
            : MakeSamples(val, part, noise, HardwareThreads());
    BEVEL_ASSIGN_OR_RETURN(Batch batch, Collate(val, model_config, samples));
    AutocastScope autocast(bf16, device);
    torch::Tensor out = model->forward(batch.inputs.to(device));
    sum += Loss(out, batch.targets.to(device), delta).item<double>() * part.size();
  }
  return val.size() == 0 ? std::nan("") : sum / val.size();
}

}  // namespace

std::string DescribeDevice(const TrainConfig& config) {
  const torch::Device device = ResolveDevice(config);
  return absl::StrCat(device.is_cuda() ? "cuda" : "cpu", ", ",
                      UseBf16(config, device) ? "bf16 autocast" : "float32", ", ",
                      torch::get_num_threads(), " intra-op threads");
}

absl::StatusOr<CheckpointMeta> Train(const TrainSetup& setup, const WindowDataset& train,
                                     const WindowDataset* val) {
  CheckpointMeta meta = setup.meta;
  const TrainConfig& tc = setup.meta.train();
  const ModelConfig& mc = setup.meta.model();
  if (train.size() == 0) return absl::InvalidArgumentError("Train: no training windows");
  if ((setup.train_tracks != nullptr && setup.train_tracks->size() != train.size()) ||
      (setup.val_tracks != nullptr &&
       (val == nullptr || setup.val_tracks->size() != val->size()))) {
    return absl::InvalidArgumentError("Train: fixed tracks do not match the datasets' windows");
  }
  const torch::Device device = ResolveDevice(tc);
  if (device.is_cuda() && !torch::cuda::is_available()) {
    return absl::FailedPreconditionError(
        "TrainConfig.device is \"cuda\" but this LibTorch build sees no CUDA device");
  }
  const bool bf16 = UseBf16(tc, device);
  torch::set_num_threads(HardwareThreads());

  torch::manual_seed(tc.seed());
  TemporalVelocityPredictor model(mc, train.num_frames(), train.channels());
  std::vector<std::string> freeze(tc.freeze().begin(), tc.freeze().end());
  if (setup.resume && FileExists(setup.checkpoint_path)) {
    CheckpointMeta saved;
    auto loaded = LoadCheckpoint(setup.checkpoint_path, &saved);
    if (!loaded.ok()) return loaded.status();
    using google::protobuf::util::MessageDifferencer;
    if (!MessageDifferencer::Equals(saved.model(), mc) ||
        !MessageDifferencer::Equals(saved.input(), setup.meta.input()) ||
        !MessageDifferencer::Equals(saved.train(), tc)) {
      return absl::FailedPreconditionError(absl::StrCat(
          setup.checkpoint_path,
          ": cannot resume: its model, input or train config differs from this run's"));
    }
    model = *std::move(loaded);
    meta = saved;
  } else {
    if (!setup.init_checkpoint.empty()) {
      CheckpointMeta pretrained;
      auto loaded = LoadCheckpoint(setup.init_checkpoint, &pretrained);
      if (!loaded.ok()) return loaded.status();
      if (!google::protobuf::util::MessageDifferencer::Equals(pretrained.model(), mc)) {
        return absl::FailedPreconditionError(absl::StrCat(
            setup.init_checkpoint, ": its model config differs from the one to train"));
      }
      model = *std::move(loaded);
    }
    meta.set_epochs_done(0);
    meta.set_optimizer_steps(0);
    meta.clear_history();
  }
  try {
    model->Freeze(freeze);
  } catch (const std::invalid_argument& e) {
    return absl::InvalidArgumentError(absl::StrCat("TrainConfig.freeze: ", e.what()));
  }
  model->to(device);
  std::vector<torch::Tensor> trainable;
  for (torch::Tensor& p : model->parameters()) {
    if (p.requires_grad()) trainable.push_back(p);
  }
  torch::optim::AdamW optimizer(
      trainable, torch::optim::AdamWOptions(tc.learning_rate()).weight_decay(tc.weight_decay()));
  if (meta.epochs_done() > 0) {
    absl::Status s = LoadOptimizerState(setup.checkpoint_path, &optimizer);
    if (!s.ok()) return s;
  }

  const size_t n = train.size();
  const size_t batches_per_epoch = (n + tc.batch_size() - 1) / tc.batch_size();
  const size_t steps_per_epoch =
      (batches_per_epoch + tc.accumulation_steps() - 1) / tc.accumulation_steps();
  const double total_steps = static_cast<double>(steps_per_epoch) * tc.epochs();
  auto lr_at = [&](int64_t step) {
    const double progress = std::min(1.0, step / total_steps);
    return tc.min_learning_rate() +
           0.5 * (tc.learning_rate() - tc.min_learning_rate()) * (1.0 + std::cos(M_PI * progress));
  };

  const bool validate = val != nullptr && tc.validate() && val->size() > 0;

  const bool tty = isatty(fileno(stderr));
  const Clock::time_point run_start = Clock::now();
  const int first_epoch = meta.epochs_done();
  size_t samples_this_run = 0;
  for (int epoch = first_epoch; epoch < tc.epochs(); ++epoch) {
    const Clock::time_point epoch_start = Clock::now();
    // Everything random in an epoch is a function of (seed, epoch): resuming is exact.
    torch::manual_seed(EpochNoiseSeed(tc.seed(), 1000 + epoch) >> 1);
    std::vector<size_t> order(n);
    for (size_t i = 0; i < n; ++i) order[i] = i;
    std::mt19937_64 shuffle_rng(EpochNoiseSeed(tc.seed(), epoch));
    for (size_t i = n - 1; i > 0; --i) {
      std::swap(order[i], order[shuffle_rng() % (i + 1)]);
    }
    std::vector<std::vector<size_t>> batches(batches_per_epoch);
    for (size_t i = 0; i < n; ++i) batches[i / tc.batch_size()].push_back(order[i]);
    estimation::NoiseConfig noise_config = setup.train_noise;
    if (tc.resample_noise()) noise_config.set_seed(EpochNoiseSeed(setup.train_noise.seed(), epoch));
    const estimation::BoxNoise noise(noise_config);
    Prefetcher prefetch(train, batches, noise, setup.train_tracks, tc.data_threads());

    model->SetTraining(true);
    optimizer.zero_grad();
    double loss_sum = 0;
    size_t seen = 0;
    Clock::time_point last_print = Clock::now();
    for (size_t b = 0; b < batches_per_epoch; ++b) {
      const size_t group_begin = b - b % tc.accumulation_steps();
      const size_t group_size =
          std::min<size_t>(tc.accumulation_steps(), batches_per_epoch - group_begin);
      BEVEL_ASSIGN_OR_RETURN(Batch batch, Collate(train, mc, prefetch.Next()));
      torch::Tensor loss;
      {
        AutocastScope autocast(bf16, device);
        torch::Tensor out = model->forward(batch.inputs.to(device));
        loss = Loss(out, batch.targets.to(device), tc.huber_delta());
      }
      (loss / static_cast<double>(group_size)).backward();
      const size_t bs = batch.targets.size(0);
      loss_sum += loss.item<double>() * bs;
      seen += bs;
      samples_this_run += bs;
      if (b + 1 == group_begin + group_size) {
        torch::nn::utils::clip_grad_norm_(trainable, tc.grad_clip_norm());
        const double lr = lr_at(meta.optimizer_steps());
        for (auto& group : optimizer.param_groups()) {
          static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
        }
        optimizer.step();
        optimizer.zero_grad();
        meta.set_optimizer_steps(meta.optimizer_steps() + 1);
      }
      if (setup.show_progress &&
          (std::chrono::duration<double>(Clock::now() - last_print).count() > 2.0 ||
           b + 1 == batches_per_epoch)) {
        last_print = Clock::now();
        const double rate = samples_this_run / std::max(1e-9, SecondsSince(run_start));
        const double left =
            (static_cast<double>(tc.epochs() - epoch) * n - seen) / std::max(1e-9, rate);
        std::fprintf(stderr,
                     "%sepoch %d/%d  batch %zu/%zu  step %lld  loss %.4f  %.0f samples/s  ETA %s%s",
                     tty ? "\r" : "  ", epoch + 1, tc.epochs(), b + 1, batches_per_epoch,
                     static_cast<long long>(meta.optimizer_steps()), loss_sum / seen, rate,
                     FormatDuration(left).c_str(), tty ? "   " : "\n");
      }
    }
    EpochRecord* record = meta.add_history();
    record->set_epoch(epoch + 1);
    record->set_train_loss(loss_sum / seen);
    double val_loss = std::nan("");
    if (validate) {
      BEVEL_ASSIGN_OR_RETURN(
          val_loss, ValidationLoss(model, *val, setup, mc, device, bf16, tc.huber_delta()));
    }
    record->set_val_loss(val_loss);
    record->set_learning_rate(lr_at(meta.optimizer_steps()));
    record->set_seconds(SecondsSince(epoch_start));
    record->set_samples_per_second(seen / record->seconds());
    meta.set_epochs_done(epoch + 1);
    if (setup.show_progress) {
      std::fprintf(stderr, "%sepoch %d/%d  train loss %.4f  val loss %.4f  %.1f s\n",
                   tty ? "\r" : "  ", epoch + 1, tc.epochs(), record->train_loss(),
                   record->val_loss(), record->seconds());
    }
    if (!setup.checkpoint_path.empty()) {
      absl::Status s = SaveCheckpoint(setup.checkpoint_path, meta, model, &optimizer);
      if (!s.ok()) return s;
    }
    if (setup.stop_after_epochs > 0 && meta.epochs_done() >= setup.stop_after_epochs) break;
  }
  return meta;
}

}  // namespace bevel::learning
