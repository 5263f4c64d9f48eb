#include "learning/distributed.h"

#include <cstdlib>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"

namespace bevel::learning {
namespace {

absl::Status IntFrom(const char* name, int* out) {
  const char* value = std::getenv(name);
  if (value == nullptr || *value == '\0') return absl::OkStatus();
  if (!absl::SimpleAtoi(value, out)) {
    return absl::InvalidArgumentError(
        absl::StrCat("environment variable ", name, "='", value, "' is not an integer"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<DistributedEnv> DistributedEnvFromEnvironment() {
  DistributedEnv env;
  for (auto [name, field] : {std::pair<const char*, int*>{"WORLD_SIZE", &env.world_size},
                             {"RANK", &env.rank},
                             {"LOCAL_RANK", &env.local_rank},
                             {"LOCAL_WORLD_SIZE", &env.local_world_size},
                             {"MASTER_PORT", &env.master_port}}) {
    if (absl::Status s = IntFrom(name, field); !s.ok()) return s;
  }
  if (std::getenv("LOCAL_WORLD_SIZE") == nullptr) env.local_world_size = env.world_size;
  if (const char* addr = std::getenv("MASTER_ADDR"); addr != nullptr && *addr != '\0') {
    env.master_addr = addr;
  }
  if (const char* t = std::getenv("BEVEL_COLLECTIVE_TIMEOUT_S"); t != nullptr && *t != '\0') {
    if (!absl::SimpleAtod(t, &env.timeout_s) || !(env.timeout_s > 0)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "environment variable BEVEL_COLLECTIVE_TIMEOUT_S='", t, "' is not a positive number"));
    }
  }
  if (env.world_size < 1 || env.world_size > 4096) {
    return absl::InvalidArgumentError(
        absl::StrCat("environment variable WORLD_SIZE=", env.world_size, " is not in [1, 4096]"));
  }
  if (env.rank < 0 || env.rank >= env.world_size) {
    return absl::InvalidArgumentError(absl::StrCat(
        "environment variable RANK=", env.rank, " is not in [0, WORLD_SIZE=", env.world_size, ")"));
  }
  if (env.local_world_size < 1 || env.local_world_size > env.world_size) {
    return absl::InvalidArgumentError(
        absl::StrCat("environment variable LOCAL_WORLD_SIZE=", env.local_world_size,
                     " is not in [1, ", env.world_size, "]"));
  }
  if (env.master_port < 1 || env.master_port > 65535) {
    return absl::InvalidArgumentError(absl::StrCat(
        "environment variable MASTER_PORT=", env.master_port, " is not in [1, 65535]"));
  }
  return env;
}

}  // namespace bevel::learning
