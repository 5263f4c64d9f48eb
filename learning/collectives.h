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

#include <torch/torch.h>
#include <torch/csrc/distributed/c10d/ProcessGroup.hpp>
#include <torch/csrc/distributed/c10d/Store.hpp>

#include <memory>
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
  // The gradients of `params` summed over the ranks and divided by world_size, in place. The
  // gradients are packed into buckets of about `bucket_bytes`, each one all-reduce; all
  // buckets are in flight at once. A parameter without a gradient counts as zeros.
  absl::Status AverageGradients(const std::vector<torch::Tensor>& params,
                                size_t bucket_bytes = size_t{25} << 20);
  // Element-wise sums over the ranks (loss sums and sample counts).
  absl::StatusOr<std::vector<double>> Sum(const std::vector<double>& values);
  absl::Status Barrier();

 private:
  explicit Collectives(const DistributedEnv& env) : env_(env) {}
  // A collective's failure: which peers are gone, and c10d's message.
  absl::Status Failure(const std::string& what, const std::exception& e) const;

  DistributedEnv env_;
  c10::intrusive_ptr<c10d::Store> store_;
  c10::intrusive_ptr<c10d::ProcessGroup> group_;
  // Each rank's host name and process id, exchanged at the rendezvous.
  std::vector<std::pair<std::string, int>> peers_;
};

}  // namespace bevel::learning

#endif  // BEVEL_LEARNING_COLLECTIVES_H_
