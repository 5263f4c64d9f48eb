#include "learning/trainer.h"

#include <unistd.h>

#include <ATen/autocast_mode.h>
#include <torch/torch.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/file.h"
#include "base/parallel.h"
#include "base/status_macros.h"
#include "learning/batch.h"
#include "learning/checkpoint.h"
#include "learning/collectives.h"
#include "learning/cpu_kernels.h"
#include "learning/learning_config.h"
#include "learning/model.h"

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
        batches_.size(), threads, kDepth,
        [this](size_t b, int worker) { return Build(b, worker); });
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

// The Huber loss of the velocity, plus, with the covariance head (5 columns), its weighted
// negative log-likelihood.
torch::Tensor Loss(const torch::Tensor& out, const torch::Tensor& target, const TrainConfig& tc) {
  const torch::Tensor huber = torch::nn::functional::huber_loss(
      out.slice(1, 0, 2).to(torch::kFloat32), target,
      torch::nn::functional::HuberLossFuncOptions().delta(tc.huber_delta()));
  if (out.size(1) == 2) return huber;
  return huber + tc.nll_weight() * GaussianNll(out, target);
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
                                      const torch::Device& device, bool bf16,
                                      const TrainConfig& tc) {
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
    sum += Loss(out, batch.targets.to(device), tc).item<double>() * part.size();
  }
  return val.size() == 0 ? std::nan("") : sum / val.size();
}

}  // namespace

int IntraOpThreads(const TrainConfig& config, int local_world_size) {
  if (config.intra_op_threads() > 0) return config.intra_op_threads();
  // The ranks on this machine share its cores, and the data threads take theirs.
  const int cores = std::max(1, HardwareThreads() / std::max(1, local_world_size));
  return std::max(1, cores - config.data_threads());
}

std::string DescribeDevice(const TrainConfig& config, int local_world_size) {
  const torch::Device device = ResolveDevice(config);
  return absl::StrCat(device.is_cuda() ? "cuda" : "cpu", ", ",
                      UseBf16(config, device) ? "bf16 autocast" : "float32", ", ",
                      IntraOpThreads(config, local_world_size), " intra-op threads, ",
                      DescribeCpuKernels());
}

namespace {

absl::Status CheckSetup(const TrainSetup& setup, const WindowDataset& train,
                        const WindowDataset* val) {
  if (train.size() == 0) return absl::InvalidArgumentError("Train: no training windows");
  if ((setup.train_tracks != nullptr && setup.train_tracks->size() != train.size()) ||
      (setup.val_tracks != nullptr &&
       (val == nullptr || setup.val_tracks->size() != val->size()))) {
    return absl::InvalidArgumentError("Train: fixed tracks do not match the datasets' windows");
  }
  return absl::OkStatus();
}

// The model to train: the checkpoint's when resuming (its configs must match; `meta` becomes
// its meta), else a fresh one, from pretrained weights when asked; frozen parts frozen.
std::string ResumePath(const TrainSetup& setup) {
  return setup.resume_path.empty() ? setup.checkpoint_path : setup.resume_path;
}

// `pretrained`'s weights in a network of `mc`, which adds the covariance head (started as
// torch initializes it) or drops it; every other tensor is copied by name.
absl::StatusOr<TemporalVelocityPredictor> WithCovarianceHead(TemporalVelocityPredictor pretrained,
                                                             const ModelConfig& mc,
                                                             const WindowDataset& train) {
  TemporalVelocityPredictor model(mc, train.num_frames(), train.channels());
  torch::NoGradGuard no_grad;
  const auto from_parameters = pretrained->named_parameters();
  const auto from_buffers = pretrained->named_buffers();
  auto copy = [](const torch::OrderedDict<std::string, torch::Tensor>& from,
                 torch::OrderedDict<std::string, torch::Tensor> into) -> absl::Status {
    for (auto& item : into) {
      if (absl::StartsWith(item.key(), "uncertainty.")) continue;
      const torch::Tensor* source = from.find(item.key());
      if (source == nullptr || !source->sizes().equals(item.value().sizes())) {
        return absl::InternalError(absl::StrCat("warm start: no tensor ", item.key()));
      }
      item.value().copy_(*source);
    }
    return absl::OkStatus();
  };
  BEVEL_RETURN_IF_ERROR(copy(from_parameters, model->named_parameters()));
  BEVEL_RETURN_IF_ERROR(copy(from_buffers, model->named_buffers()));
  return model;
}

absl::StatusOr<TemporalVelocityPredictor> PrepareModel(const TrainSetup& setup,
                                                       const WindowDataset& train,
                                                       CheckpointMeta* meta) {
  const TrainConfig& tc = setup.meta.train();
  const ModelConfig& mc = setup.meta.model();
  torch::manual_seed(tc.seed());
  TemporalVelocityPredictor model(mc, train.num_frames(), train.channels());
  const std::string resume_path = ResumePath(setup);
  if (setup.resume && !resume_path.empty() && FileExists(resume_path)) {
    CheckpointMeta saved;
    BEVEL_ASSIGN_OR_RETURN(model, LoadCheckpoint(resume_path, &saved));
    BEVEL_ASSIGN_OR_RETURN(const bool same, SameConfigs(saved, setup.meta.input(), mc, tc));
    if (!same) {
      return absl::FailedPreconditionError(absl::StrCat(
          resume_path,
          ": cannot resume: its model, input or train config differs from this run's"));
    }
    *meta = saved;
  } else {
    if (!setup.init_checkpoint.empty()) {
      CheckpointMeta pretrained;
      BEVEL_ASSIGN_OR_RETURN(model, LoadCheckpoint(setup.init_checkpoint, &pretrained));
      const int pretrained_channels = pretrained.normalization().bev().mean_size();
      if (!SameArchitecture(pretrained.model(), mc) ||
          pretrained.input().num_frames() != train.num_frames() ||
          pretrained_channels != train.channels()) {
        return absl::FailedPreconditionError(absl::StrFormat(
            "%s: its network (model config, %d frames, %d BEV channels) differs from the one to "
            "train (%d frames, %d BEV channels)",
            setup.init_checkpoint, pretrained.input().num_frames(), pretrained_channels,
            train.num_frames(), train.channels()));
      }
      if (pretrained.model().uncertainty() != mc.uncertainty()) {
        BEVEL_ASSIGN_OR_RETURN(model, WithCovarianceHead(model, mc, train));
      }
    }
    meta->set_epochs_done(0);
    meta->set_optimizer_steps(0);
    meta->clear_history();
  }
  try {
    model->Freeze(std::vector<std::string>(tc.freeze().begin(), tc.freeze().end()));
  } catch (const std::invalid_argument& e) {
    return absl::InvalidArgumentError(absl::StrCat("TrainConfig.freeze: ", e.what()));
  }
  return model;
}

// One training run's state between epochs: the model, its optimizer over the trainable
// parameters, the schedule, and where the progress line stands.
class TrainingRun {
 public:
  TrainingRun(const TrainSetup& setup, const WindowDataset& train, const WindowDataset* val,
              TemporalVelocityPredictor model, torch::Device device, CheckpointMeta* meta,
              Collectives* comm)
      : setup_(setup),
        comm_(comm),
        rank_(setup.distributed.rank),
        world_(std::max(1, setup.distributed.world_size)),
        tc_(setup.meta.train()),
        mc_(setup.meta.model()),
        train_(train),
        val_(val),
        model_(std::move(model)),
        device_(device),
        bf16_(UseBf16(tc_, device)),
        meta_(*meta),
        optimizer_(
            Trainable(),
            torch::optim::AdamWOptions(tc_.learning_rate()).weight_decay(tc_.weight_decay())) {
    // Data-parallel: gradients go out bucket by bucket while backward runs.
    if (comm_ != nullptr) sync_ = std::make_unique<GradientSync>(comm_, trainable_);
    const size_t n = train.size();
    global_batch_ = static_cast<size_t>(tc_.batch_size()) * world_;
    batches_per_epoch_ = (n + global_batch_ - 1) / global_batch_;
    const size_t steps_per_epoch =
        (batches_per_epoch_ + tc_.accumulation_steps() - 1) / tc_.accumulation_steps();
    total_steps_ = static_cast<double>(steps_per_epoch) * tc_.epochs();
  }

  absl::Status LoadOptimizer() {
    return meta_.epochs_done() > 0 ? LoadOptimizerState(ResumePath(setup_), &optimizer_)
                                   : absl::OkStatus();
  }

  // Trains one epoch and records it in the meta's history.
  absl::Status RunEpoch(int epoch) {
    const Clock::time_point epoch_start = Clock::now();
    std::vector<std::vector<size_t>> batches = EpochBatches(epoch);
    estimation::NoiseConfig noise_config = setup_.train_noise;
    if (tc_.resample_noise()) {
      noise_config.set_seed(EpochNoiseSeed(setup_.train_noise.seed(), epoch));
    }
    const estimation::BoxNoise noise(noise_config);
    Prefetcher prefetch(train_, batches, noise, setup_.train_tracks, tc_.data_threads());
    model_->SetTraining(true);
    optimizer_.zero_grad();
    double loss_sum = 0;
    size_t seen = 0;
    Clock::time_point last_print = Clock::now();
    for (size_t b = 0; b < batches_per_epoch_; ++b) {
      const size_t group_begin = b - b % tc_.accumulation_steps();
      const size_t group_size =
          std::min<size_t>(tc_.accumulation_steps(), batches_per_epoch_ - group_begin);
      const std::vector<Sample> samples = prefetch.Next();
      // This rank's share of the global batch; a rank whose slice of the last batch is
      // empty still takes part in the gradient all-reduce (with zeros).
      const size_t bs = samples.size();
      double batch_loss = 0;
      // The last micro-batch before a step: its backward's gradients are final.
      if (sync_ != nullptr && b + 1 == group_begin + group_size) sync_->Arm();
      if (bs > 0) {
        BEVEL_ASSIGN_OR_RETURN(Batch batch, Collate(train_, mc_, samples));
        torch::Tensor loss;
        {
          AutocastScope autocast(bf16_, device_);
          torch::Tensor out = model_->forward(batch.inputs.to(device_));
          loss = Loss(out, batch.targets.to(device_), tc_);
        }
        // Weighted so that the ranks' averaged gradient is the whole global batch's mean.
        const double weight = static_cast<double>(bs * world_) / GlobalBatchSize(b);
        (loss * (weight / static_cast<double>(group_size))).backward();
        batch_loss = loss.item<double>();
      }
      if (!std::isfinite(batch_loss)) {
        return absl::FailedPreconditionError(absl::StrFormat(
            "training stopped: epoch %d, batch %d of %d (optimizer step %d): the loss is %g; "
            "check the inputs, the normalization and TrainConfig.learning_rate",
            epoch + 1, b + 1, batches_per_epoch_, meta_.optimizer_steps(), batch_loss));
      }
      loss_sum += batch_loss * bs;
      seen += bs;
      samples_this_run_ += bs;
      if (b + 1 == group_begin + group_size) BEVEL_RETURN_IF_ERROR(Step(epoch, b));
      if (setup_.show_progress && rank_ == 0 &&
          (std::chrono::duration<double>(Clock::now() - last_print).count() > 2.0 ||
           b + 1 == batches_per_epoch_)) {
        last_print = Clock::now();
        PrintProgress(epoch, b, seen, loss_sum / seen);
      }
    }
    if (comm_ != nullptr) {
      BEVEL_ASSIGN_OR_RETURN(const std::vector<double> sums,
                             comm_->Sum({loss_sum, static_cast<double>(seen)}));
      loss_sum = sums[0];
      seen = static_cast<size_t>(sums[1]);
    }
    EpochRecord* record = meta_.add_history();
    record->set_epoch(epoch + 1);
    record->set_train_loss(loss_sum / seen);
    double val_loss = std::nan("");
    // Rank 0 validates (the others go on and wait for it in the next all-reduce).
    if (val_ != nullptr && tc_.validate() && val_->size() > 0 && rank_ == 0) {
      BEVEL_ASSIGN_OR_RETURN(val_loss,
                             ValidationLoss(model_, *val_, setup_, mc_, device_, bf16_, tc_));
    }
    record->set_val_loss(val_loss);
    record->set_learning_rate(LearningRateAt(meta_.optimizer_steps()));
    record->set_seconds(SecondsSince(epoch_start));
    record->set_samples_per_second(seen / record->seconds());
    meta_.set_epochs_done(epoch + 1);
    if (setup_.show_progress && rank_ == 0) {
      std::fprintf(stderr, "%sepoch %d/%d  train loss %.4f  val loss %.4f  %.1f s\n",
                   tty_ ? "\r" : "  ", epoch + 1, tc_.epochs(), record->train_loss(),
                   record->val_loss(), record->seconds());
    }
    return absl::OkStatus();
  }

  // A checkpoint after every epoch (atomic), when the setup names a path.
  absl::Status Checkpoint() {
    if (setup_.checkpoint_path.empty()) return absl::OkStatus();
    BEVEL_RETURN_IF_ERROR(SaveCheckpoint(setup_.checkpoint_path, meta_, model_, &optimizer_));
    return setup_.after_checkpoint ? setup_.after_checkpoint() : absl::OkStatus();
  }

 private:
  std::vector<torch::Tensor> Trainable() {
    model_->to(device_);
    std::vector<torch::Tensor> trainable;
    for (torch::Tensor& p : model_->parameters()) {
      if (p.requires_grad()) trainable.push_back(p);
    }
    trainable_ = trainable;
    return trainable;
  }

  // Windows in global batch b (the last one may be short).
  size_t GlobalBatchSize(size_t b) const {
    return std::min(global_batch_, train_.size() - b * global_batch_);
  }

  // Everything random in an epoch is a function of (seed, epoch): resuming is exact. Every
  // rank draws the same permutation and takes its slice of each global batch.
  std::vector<std::vector<size_t>> EpochBatches(int epoch) const {
    torch::manual_seed(EpochNoiseSeed(tc_.seed(), 1000 + epoch) >> 1);
    const size_t n = train_.size();
    std::vector<size_t> order(n);
    for (size_t i = 0; i < n; ++i) order[i] = i;
    std::mt19937_64 shuffle_rng(EpochNoiseSeed(tc_.seed(), epoch));
    for (size_t i = n - 1; i > 0; --i) std::swap(order[i], order[shuffle_rng() % (i + 1)]);
    std::vector<std::vector<size_t>> batches(batches_per_epoch_);
    const size_t per_rank = tc_.batch_size();
    for (size_t i = 0; i < n; ++i) {
      const size_t b = i / global_batch_, slot = i % global_batch_;
      if (slot / per_rank == static_cast<size_t>(rank_)) batches[b].push_back(order[i]);
    }
    return batches;
  }

  // Cosine decay from learning_rate to min_learning_rate over the run's steps.
  double LearningRateAt(int64_t step) const {
    const double progress = std::min(1.0, step / total_steps_);
    return tc_.min_learning_rate() + 0.5 * (tc_.learning_rate() - tc_.min_learning_rate()) *
                                         (1.0 + std::cos(M_PI * progress));
  }

  // One optimizer step; refused (nothing is updated) when the gradient is not finite.
  absl::Status Step(int epoch, size_t batch) {
    if (sync_ != nullptr) {
      BEVEL_RETURN_IF_ERROR(sync_->Finish());
      if (meta_.optimizer_steps() == 0 && rank_ == 0 && setup_.show_progress) {
        std::fprintf(stderr,
                     "  data-parallel: %d gradient buckets, %d of them sent during backward\n",
                     sync_->num_buckets(), sync_->overlapped_buckets());
      }
    }
    const double norm = torch::nn::utils::clip_grad_norm_(trainable_, tc_.grad_clip_norm());
    if (!std::isfinite(norm)) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "training stopped: epoch %d, batch %d of %d (optimizer step %d): the gradient norm is "
          "%g",
          epoch + 1, batch + 1, batches_per_epoch_, meta_.optimizer_steps() + 1, norm));
    }
    const double lr = LearningRateAt(meta_.optimizer_steps());
    for (auto& group : optimizer_.param_groups()) {
      static_cast<torch::optim::AdamWOptions&>(group.options()).lr(lr);
    }
    optimizer_.step();
    optimizer_.zero_grad();
    meta_.set_optimizer_steps(meta_.optimizer_steps() + 1);
    return absl::OkStatus();
  }

  void PrintProgress(int epoch, size_t batch, size_t seen, double loss) const {
    const double rate = samples_this_run_ / std::max(1e-9, SecondsSince(run_start_));
    const double left =
        (static_cast<double>(tc_.epochs() - epoch) * train_.size() - seen) / std::max(1e-9, rate);
    std::fprintf(stderr,
                 "%sepoch %d/%d  batch %zu/%zu  step %lld  loss %.4f  %.0f samples/s  ETA %s%s",
                 tty_ ? "\r" : "  ", epoch + 1, tc_.epochs(), batch + 1, batches_per_epoch_,
                 static_cast<long long>(meta_.optimizer_steps()), loss, rate,
                 FormatDuration(left).c_str(), tty_ ? "   " : "\n");
  }

  const TrainSetup& setup_;
  Collectives* comm_;
  const int rank_;
  const size_t world_;
  size_t global_batch_ = 0;
  const TrainConfig& tc_;
  const ModelConfig& mc_;
  const WindowDataset& train_;
  const WindowDataset* val_;
  TemporalVelocityPredictor model_;
  const torch::Device device_;
  const bool bf16_;
  CheckpointMeta& meta_;
  std::vector<torch::Tensor> trainable_;
  torch::optim::AdamW optimizer_;
  std::unique_ptr<GradientSync> sync_;  // after the optimizer: it holds trainable_'s hooks
  size_t batches_per_epoch_ = 0;
  double total_steps_ = 0;
  const bool tty_ = isatty(fileno(stderr));
  const Clock::time_point run_start_ = Clock::now();
  size_t samples_this_run_ = 0;
};

}  // namespace

absl::StatusOr<CheckpointMeta> Train(const TrainSetup& setup, const WindowDataset& train,
                                     const WindowDataset* val) {
  BEVEL_RETURN_IF_ERROR(CheckSetup(setup, train, val));
  const TrainConfig& tc = setup.meta.train();
  const torch::Device device = ResolveDevice(tc);
  if (device.is_cuda() && !torch::cuda::is_available()) {
    return absl::FailedPreconditionError(
        "TrainConfig.device is \"cuda\" but this LibTorch build sees no CUDA device");
  }
  torch::set_num_threads(IntraOpThreads(tc, setup.distributed.local_world_size));
  std::unique_ptr<Collectives> comm;
  if (setup.distributed.enabled()) {
    BEVEL_ASSIGN_OR_RETURN(comm, Collectives::Connect(setup.distributed, device.is_cuda()));
  }
  CheckpointMeta meta = setup.meta;
  BEVEL_ASSIGN_OR_RETURN(TemporalVelocityPredictor model, PrepareModel(setup, train, &meta));
  // A resumed run keeps the first one's record; where the two differ, the numbers can too.
  if (!meta.has_compute()) {
    meta.set_compute(DescribeDevice(tc, setup.distributed.local_world_size));
  }
  if (comm != nullptr) {
    // Every rank starts from rank 0's weights (and buffers: BatchNorm's running statistics).
    std::vector<torch::Tensor> state = model->parameters();
    for (const torch::Tensor& b : model->buffers()) state.push_back(b);
    BEVEL_RETURN_IF_ERROR(comm->Broadcast(state));
  }
  TrainingRun run(setup, train, val, std::move(model), device, &meta, comm.get());
  BEVEL_RETURN_IF_ERROR(run.LoadOptimizer());
  for (int epoch = meta.epochs_done(); epoch < tc.epochs(); ++epoch) {
    BEVEL_RETURN_IF_ERROR(run.RunEpoch(epoch));
    BEVEL_RETURN_IF_ERROR(run.Checkpoint());
    if (setup.stop_after_epochs > 0 && meta.epochs_done() >= setup.stop_after_epochs) break;
  }
  return meta;
}

}  // namespace bevel::learning
