// Data-parallel collectives on PyTorch's c10d: a TCPStore rendezvous (rank 0 serves it at
// MASTER_ADDR:MASTER_PORT) and a Gloo process group on CPU (NCCL with a CUDA LibTorch, chosen
// at build time: third_party/libtorch). Every collective has the env's timeout; a failure is a
// Status that names the ranks found gone (a peer's process on this host that has exited) and
// c10d's own message. LibTorch header: learning/ internal.
//
//   BEVEL_ASSIGN_OR_RETURN(auto comm, Collectives::Connect(env));
//   BEVEL_RETURN_IF_ERROR(comm->Broadcast(model->parameters()));   // rank 0's weights
//   loss.backward();
//   BEVEL_RETURN_IF_ERROR(comm->AverageGradients(trainable));
#ifndef BEVEL_LEARNING_COLLECTIVES_H_
#define BEVEL_LEARNING_COLLECTIVES_H_

#include <torch/csrc/autograd/function.h>
#include <torch/csrc/autograd/function_hook.h>
#include <torch/csrc/autograd/variable.h>
#include <torch/torch.h>
#include <torch/csrc/distributed/c10d/ProcessGroup.hpp>
#include <torch/csrc/distributed/c10d/Store.hpp>

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "learning/distributed.h"

namespace bevel::learning {

class Collectives {
 public:
  static absl::StatusOr<std::unique_ptr<Collectives>> Connect(const DistributedEnv& env,
                                                              bool cuda = false);
  ~Collectives();

  const DistributedEnv& env() const { return env_; }
  std::string backend() const;

  // Rank 0's values into every rank's tensors, in place (parameters and buffers at the start).
  absl::Status Broadcast(const std::vector<torch::Tensor>& tensors);
  // The gradients of `params` summed over the ranks and divided by world_size, in place, after
  // backward: GradientSync's buckets (about `bucket_bytes`), all sent at once. A parameter
  // without a gradient counts as zeros.
  absl::Status AverageGradients(const std::vector<torch::Tensor>& params,
                                size_t bucket_bytes = size_t{25} << 20);
  // Element-wise sums over the ranks (loss sums and sample counts).
  absl::StatusOr<std::vector<double>> Sum(const std::vector<double>& values);
  absl::Status Barrier();

 private:
  explicit Collectives(const DistributedEnv& env) : env_(env) {}
  friend class GradientSync;
  // A collective's failure: which peers are gone, and c10d's message.
  absl::Status Failure(const std::string& what, const std::exception& e) const;
  absl::Status Failure(const std::string& what, const std::string& message) const;

  DistributedEnv env_;
  c10::intrusive_ptr<c10d::Store> store_;
  c10::intrusive_ptr<c10d::ProcessGroup> group_;
  // Each rank's host name and process id, exchanged at the rendezvous.
  std::vector<std::pair<std::string, int>> peers_;
};

// Gradient averaging that overlaps the backward pass, as PyTorch's DDP reducer does: a post
// hook on each trainable parameter's gradient accumulator marks it ready; parameters are
// bucketed (about bucket_bytes each) in reverse order, the order backward reaches them, and a
// bucket's all-reduce starts as soon as it and every bucket before it are ready (the same order
// on every rank), while backward goes on with the rest. Finish() starts what is left (a
// parameter that got no gradient counts as zeros), waits, and writes the averages back.
//
//   GradientSync sync(comm, trainable);
//   sync.Arm();        // before the backward whose gradients are final (the last micro-batch)
//   loss.backward();   // buckets go out as their gradients arrive
//   BEVEL_RETURN_IF_ERROR(sync.Finish());  // then clip and step
class GradientSync {
 public:
  // 4 MiB buckets: the paper model's 17.9 MB of gradients in 6, the first of which goes out
  // while backward still has most of the encoders to do.
  GradientSync(Collectives* comm, std::vector<torch::Tensor> params,
               size_t bucket_bytes = size_t{4} << 20);
  ~GradientSync();
  GradientSync(const GradientSync&) = delete;
  GradientSync& operator=(const GradientSync&) = delete;

  void Arm();
  absl::Status Finish();
  // Buckets whose all-reduce started during the last backward (before Finish).
  int overlapped_buckets() const { return overlapped_; }
  int num_buckets() const { return static_cast<int>(buckets_.size()); }

 private:
  struct Hook;
  void Ready(size_t param);
  // Starts buckets next_ ... while they are complete (all, when `all`).
  void LaunchInOrder(bool all);

  Collectives* comm_;
  std::vector<torch::Tensor> params_;
  std::vector<std::vector<size_t>> buckets_;  // parameter indices
  std::vector<size_t> bucket_of_;
  std::vector<std::pair<std::shared_ptr<torch::autograd::Node>, uintptr_t>> hooks_;
  std::mutex mutex_;
  bool armed_ = false;
  std::vector<bool> ready_;
  std::vector<size_t> ready_count_;
  size_t next_ = 0;
  int overlapped_ = 0;
  std::vector<torch::Tensor> flat_;
  std::vector<c10::intrusive_ptr<c10d::Work>> work_;
  std::string error_;  // a failure inside a hook, reported by Finish
};

}  // namespace bevel::learning

#endif  // BEVEL_LEARNING_COLLECTIVES_H_
