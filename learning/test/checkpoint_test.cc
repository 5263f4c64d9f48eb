// Checkpoints as persisted artefacts (issue 29, family 2): a checksum over the file's bytes,
// checked before LibTorch parses them, so that any flipped byte is DataLoss naming the file and
// never an abort; bytes that keep that checksum valid reach LibTorch and still give a status;
// and no checkpoint with a non-finite weight or optimizer moment is written or loaded.
#include "learning/checkpoint.h"

#include <random>
#include <string>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/fnv.h"
#include "base/status_matchers.h"
#include "base/test_dir.h"
#include "gtest/gtest.h"
#include "learning/test/small_model.h"

namespace bevel::learning {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr size_t kHeaderBytes = 28;  // "BEVELCKPT1\n", 16 hex digits, '\n'

struct Saved {
  std::string path, bytes;
};

// A small model after one AdamW step (so the optimizer has its moments), saved.
Saved SaveSmall(const std::string& name) {
  const ModelConfig model = SmallModel();
  torch::manual_seed(5);
  TemporalVelocityPredictor net(model, 4, 22);
  torch::optim::AdamW optimizer(net->parameters(), torch::optim::AdamWOptions(1e-3));
  torch::Tensor loss = torch::zeros({});
  for (const auto& p : net->parameters()) loss = loss + p.sum();
  loss.backward();
  optimizer.step();
  CheckpointMeta meta;
  *meta.mutable_model() = model;
  meta.mutable_input()->set_num_frames(4);
  for (int c = 0; c < 22; ++c) meta.mutable_normalization()->mutable_bev()->add_mean(0);
  const std::string path = absl::StrCat(TestDir(), "_", name);
  EXPECT_OK(SaveCheckpoint(path, meta, net, &optimizer));
  return {path, *ReadFileToString(path)};
}

// `payload` framed as SaveCheckpoint frames it, computed here independently.
std::string Frame(const std::string& payload) {
  Fnv1a64 hash;
  hash.Mix(payload.data(), payload.size());
  return absl::StrCat("BEVELCKPT1\n", absl::Hex(hash.value(), absl::kZeroPad16), "\n", payload);
}

absl::Status LoadBoth(const std::string& path) {
  CheckpointMeta meta;
  auto model = LoadCheckpoint(path, &meta);
  if (!model.ok()) return model.status();
  torch::optim::AdamW optimizer((*model)->parameters(), torch::optim::AdamWOptions(1e-3));
  return LoadOptimizerState(path, &optimizer);
}

TEST(CheckpointTest, TheFileCarriesTheChecksumOfItsBytes) {
  const Saved s = SaveSmall("framed.pt");
  ASSERT_GT(s.bytes.size(), kHeaderBytes);
  EXPECT_EQ(s.bytes, Frame(s.bytes.substr(kHeaderBytes)));
  EXPECT_OK(LoadBoth(s.path));
  // A checkpoint written before the header (LibTorch's archive alone) still loads.
  const std::string old = s.path + ".old";
  ASSERT_OK(WriteFileAtomically(old, s.bytes.substr(kHeaderBytes)));
  EXPECT_OK(LoadBoth(old));
}

TEST(CheckpointTest, EveryFlippedByteIsDataLossNamingTheFile) {
  const Saved s = SaveSmall("flips.pt");
  std::mt19937_64 rng(11);
  const std::string bad = s.path + ".bad";
  for (int trial = 0; trial < 200; ++trial) {
    std::string bytes = s.bytes;
    // The header's bytes too, one trial in ten.
    const size_t at = trial % 10 == 0 ? rng() % kHeaderBytes : rng() % bytes.size();
    bytes[at] = static_cast<char>(bytes[at] ^ (1 + rng() % 255));
    ASSERT_OK(WriteFileAtomically(bad, bytes));
    EXPECT_THAT(LoadBoth(bad), StatusIs(absl::StatusCode::kDataLoss, HasSubstr(bad)))
        << "byte " << at;
  }
  // Truncated anywhere: the same.
  for (size_t size : {size_t{0}, size_t{5}, kHeaderBytes - 1, kHeaderBytes, s.bytes.size() / 2}) {
    ASSERT_OK(WriteFileAtomically(bad, s.bytes.substr(0, size)));
    EXPECT_THAT(LoadBoth(bad), StatusIs(absl::StatusCode::kDataLoss, HasSubstr(bad))) << size;
  }
}

TEST(CheckpointTest, BytesThatKeepTheChecksumValidReachLibTorchAndGiveAStatus) {
  const Saved s = SaveSmall("valid_checksum.pt");
  const std::string payload = s.bytes.substr(kHeaderBytes);
  std::mt19937_64 rng(12);
  const std::string bad = s.path + ".bad";
  int refused = 0;
  for (int trial = 0; trial < 100; ++trial) {
    std::string mutated = payload;
    const size_t at = rng() % mutated.size();
    mutated[at] = static_cast<char>(mutated[at] ^ (1 + rng() % 255));
    ASSERT_OK(WriteFileAtomically(bad, Frame(mutated)));
    const absl::Status status = LoadBoth(bad);  // must return, whatever it says
    if (!status.ok()) {
      ++refused;
      EXPECT_EQ(status.code(), absl::StatusCode::kDataLoss) << status;
      EXPECT_THAT(std::string(status.message()), HasSubstr(bad));
    }
  }
  // Some land where the zip's records, the pickles, the meta or the content checksum refuse
  // them (a byte of the optimizer's moments, or the zip's padding, loads).
  EXPECT_GT(refused, 10);
}

TEST(CheckpointTest, NoNonFiniteTensorIsEverWritten) {
  const ModelConfig model = SmallModel();
  TemporalVelocityPredictor net(model, 4, 22);
  CheckpointMeta meta;
  *meta.mutable_model() = model;
  meta.mutable_input()->set_num_frames(4);
  for (int c = 0; c < 22; ++c) meta.mutable_normalization()->mutable_bev()->add_mean(0);
  const std::string path = TestDir() + "_nan.pt";
  // A NaN in the optimizer's second moment.
  torch::optim::AdamW optimizer(net->parameters(), torch::optim::AdamWOptions(1e-3));
  torch::Tensor loss = torch::zeros({});
  for (const auto& p : net->parameters()) loss = loss + p.sum();
  loss.backward();
  optimizer.step();
  {
    torch::NoGradGuard no_grad;
    auto& state = static_cast<torch::optim::AdamWParamState&>(*optimizer.state().begin()->second);
    state.exp_avg_sq().view(-1)[0] = std::nan("");
  }
  EXPECT_THAT(SaveCheckpoint(path, meta, net, &optimizer),
              StatusIs(absl::StatusCode::kFailedPrecondition,
                       AllOf(HasSubstr(path), HasSubstr("exp_avg_sq"), HasSubstr("non-finite"))));
  EXPECT_FALSE(FileExists(path));
  // A NaN weight.
  {
    torch::NoGradGuard no_grad;
    net->named_parameters().begin()->value().view(-1)[0] = std::nan("");
  }
  const std::string first = net->named_parameters().begin()->key();
  EXPECT_THAT(SaveCheckpoint(path, meta, net, nullptr),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr(first)));
  EXPECT_FALSE(FileExists(path));
}

}  // namespace
}  // namespace bevel::learning
