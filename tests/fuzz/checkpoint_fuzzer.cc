// The checkpoint loader (learning/checkpoint.h). Each input is loaded twice, as `evaluate`,
// `train --resume` and the refiner load a checkpoint (ReadCheckpointMeta, LoadCheckpoint, and,
// when a model loads, LoadOptimizerState into an AdamW over its parameters):
//   1. as the file's bytes, so the file checksum rejects almost every mutation;
//   2. with the checksum made valid again (the header rewritten, or put in front of an input
//      that has none), so that the body's parser, the meta's checks and every tensor's checks
//      see the mutated bytes.
// Each must return a model or an error Status: an abort, an uncaught exception, a sanitizer
// report or an allocation past libFuzzer's limit is a finding. Seeds: corpus/checkpoint_fuzzer,
// written by checkpoint_corpus_main.cc.
#include <cstddef>
#include <cstdint>
#include <string>

#include <torch/torch.h>

#include "absl/strings/str_cat.h"
#include "base/fnv.h"
#include "learning/checkpoint.h"
#include "learning/model.h"
#include "tests/fuzz/fuzz_support.h"

namespace {

constexpr char kMagic[] = "BEVELCKPT2\n";
constexpr size_t kMagicBytes = sizeof(kMagic) - 1;
constexpr size_t kHeaderBytes = kMagicBytes + 17;

// The archive part of `bytes` with a header whose checksum matches it.
std::string Resigned(const std::string& bytes) {
  const bool framed = bytes.compare(0, kMagicBytes, kMagic) == 0 && bytes.size() >= kHeaderBytes;
  const std::string archive = framed ? bytes.substr(kHeaderBytes) : bytes;
  bevel::Fnv1a64 hash;
  hash.Mix(archive.data(), archive.size());
  return absl::StrCat(kMagic, absl::Hex(hash.value(), absl::kZeroPad16), "\n", archive);
}

void LoadEveryWay(const std::string& path) {
  bevel::fuzz::Report("ReadCheckpointMeta", bevel::learning::ReadCheckpointMeta(path).status());
  bevel::learning::CheckpointMeta meta;
  auto model = bevel::learning::LoadCheckpoint(path, &meta);
  bevel::fuzz::Report("LoadCheckpoint", model.status());
  if (!model.ok()) return;
  torch::optim::AdamW optimizer((*model)->parameters());
  bevel::fuzz::Report("LoadOptimizerState", bevel::learning::LoadOptimizerState(path, &optimizer));
}

struct State {
  std::string dir = bevel::fuzz::MakeTempDir("checkpoint-fuzzer");
  std::string path = dir + "/checkpoint.pt";
  State() { torch::set_num_threads(1); }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static State& state = *new State();
  const std::string bytes(bevel::fuzz::Bytes(data, size));
  bevel::fuzz::WriteFileOrDie(state.path, bytes);
  LoadEveryWay(state.path);
  bevel::fuzz::WriteFileOrDie(state.path, Resigned(bytes));
  LoadEveryWay(state.path);
  return 0;
}
