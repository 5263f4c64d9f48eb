// Data-parallel training's process layout, as torchrun sets it in the environment: RANK,
// WORLD_SIZE, LOCAL_RANK, MASTER_ADDR, MASTER_PORT (docs/distributed.md maps Slurm's and
// Kubernetes' variables onto them). No LibTorch here; learning/collectives.h does the talking.
#ifndef BEVEL_LEARNING_DISTRIBUTED_H_
#define BEVEL_LEARNING_DISTRIBUTED_H_

#include <string>

#include "absl/status/statusor.h"

namespace bevel::learning {

struct DistributedEnv {
  int rank = 0;
  int world_size = 1;
  int local_rank = 0;
  // Processes on this machine (LOCAL_WORLD_SIZE; default: all of them): they share its cores.
  int local_world_size = 1;
  std::string master_addr = "127.0.0.1";
  int master_port = 29500;
  // Seconds a collective (and the rendezvous) may wait for the other ranks before it fails.
  double timeout_s = 300;
  bool enabled() const { return world_size > 1; }
  bool is_main() const { return rank == 0; }
};

// From the environment; unset WORLD_SIZE means one process. Errors name the variable and its
// value (not an integer, rank outside [0, WORLD_SIZE), a port outside 1..65535). BEVEL_
// COLLECTIVE_TIMEOUT_S, when set, overrides the timeout.
absl::StatusOr<DistributedEnv> DistributedEnvFromEnvironment();

}  // namespace bevel::learning

#endif  // BEVEL_LEARNING_DISTRIBUTED_H_
