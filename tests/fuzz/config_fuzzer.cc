// The experiment config loader with its resolve step: the input is written as a text-proto
// config and LoadExperimentConfig(path, "") reads it strictly, follows its base chain, fills
// every default and resolves every section (windows, noise, estimators, LiDAR, input, model,
// train, transfer). It must return a config or an error Status. Beside the input lies a valid
// base.textproto (and the input's own file), so that `base: "base.textproto"` and base cycles
// are reachable.
#include <cstddef>
#include <cstdint>
#include <string>

#include "experiments/pipeline.h"
#include "tests/fuzz/fuzz_support.h"

namespace {

struct State {
  std::string dir = bevel::fuzz::MakeTempDir("config-fuzzer");
  std::string path = dir + "/config.textproto";
  State() {
    bevel::fuzz::WriteFileOrDie(dir + "/base.textproto",
                                "name: \"b\"\nmodel { bev_stage_channels: [8, 16, 32] }\n");
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static State& state = *new State();
  bevel::fuzz::WriteFileOrDie(state.path, bevel::fuzz::Bytes(data, size));
  const auto config = bevel::experiments::LoadExperimentConfig(state.path, "");
  bevel::fuzz::Report("LoadExperimentConfig", config.status());
  return 0;
}
