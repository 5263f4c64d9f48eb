// Checkpoints as persisted artefacts (issue 29, family 2): a checksum over the file's bytes,
// checked before they are parsed, so that any flipped byte is DataLoss naming the file; bytes
// that keep that checksum valid reach the parser and the tensor checks and still give a status
// (no byte reaches LibTorch's parser, which aborts on some); a save and a load give back every
// weight and optimizer moment bit for bit; an earlier build's LibTorch archive is refused, naming
// the converter; and no checkpoint with a non-finite weight or optimizer moment is written or
// loaded.
#include "learning/checkpoint.h"

#include <random>
#include <string>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/fnv.h"
#include "base/status_matchers.h"
#include "base/test_dir.h"
#include "base/textproto.h"
#include "gtest/gtest.h"
#include "learning/legacy_checkpoint.h"
#include "learning/test/small_model.h"

namespace bevel::learning {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr size_t kHeaderBytes = 28;  // "BEVELCKPT2\n", 16 hex digits, '\n'

// The meta of a 4-frame, 22-channel checkpoint of `model`.
CheckpointMeta SmallMeta(const ModelConfig& model) {
  CheckpointMeta meta;
  *meta.mutable_model() = model;
  meta.mutable_input()->set_num_frames(4);
  for (int c = 0; c < 22; ++c) meta.mutable_normalization()->mutable_bev()->add_mean(0);
  return meta;
}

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
  CheckpointMeta meta = SmallMeta(model);
  const std::string path = absl::StrCat(TestDir(), "_", name);
  EXPECT_OK(SaveCheckpoint(path, meta, net, &optimizer));
  return {path, *ReadFileToString(path)};
}

// `payload` framed as SaveCheckpoint frames it, computed here independently.
std::string Frame(const std::string& payload) {
  Fnv1a64 hash;
  hash.Mix(payload.data(), payload.size());
  return absl::StrCat("BEVELCKPT2\n", absl::Hex(hash.value(), absl::kZeroPad16), "\n", payload);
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
  // An earlier build's checkpoints (LibTorch archives, with the version-1 header or none) are
  // refused before a byte is parsed, naming the converter.
  const std::string old = s.path + ".old";
  for (const std::string& start :
       {std::string("BEVELCKPT1\n0123456789abcdef\nPK"), std::string("PK\x03\x04\x14\x00")}) {
    ASSERT_OK(WriteFileAtomically(old, start + std::string(100, 'x')));
    EXPECT_THAT(LoadBoth(old),
                StatusIs(absl::StatusCode::kFailedPrecondition,
                         AllOf(HasSubstr(old), HasSubstr("//tools:convert_checkpoint"))));
  }
}

// What is saved is what loads: every weight, buffer and AdamW moment bit for bit, and the step.
TEST(CheckpointTest, SaveThenLoadGivesEveryTensorBack) {
  const ModelConfig model = SmallModel();
  torch::manual_seed(6);
  TemporalVelocityPredictor net(model, 4, 22);
  torch::optim::AdamW optimizer(net->parameters(), torch::optim::AdamWOptions(1e-3));
  for (int step = 0; step < 3; ++step) {
    optimizer.zero_grad();
    torch::Tensor loss = torch::zeros({});
    for (const auto& p : net->parameters()) loss = loss + (p * p).sum();
    loss.backward();
    optimizer.step();
  }
  CheckpointMeta meta = SmallMeta(model);
  meta.set_epochs_done(2);
  const std::string path = TestDir() + "_round_trip.pt";
  ASSERT_OK(SaveCheckpoint(path, meta, net, &optimizer));
  CheckpointMeta loaded_meta;
  ASSERT_OK_AND_ASSIGN(TemporalVelocityPredictor loaded, LoadCheckpoint(path, &loaded_meta));
  EXPECT_EQ(loaded_meta.SerializeAsString(), meta.SerializeAsString());
  const auto a = net->named_parameters(), b = loaded->named_parameters();
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i)
    EXPECT_TRUE(torch::equal(a[i].value(), b[i].value())) << a[i].key();
  const auto ab = net->named_buffers(), bb = loaded->named_buffers();
  ASSERT_EQ(ab.size(), bb.size());
  for (size_t i = 0; i < ab.size(); ++i)
    EXPECT_TRUE(torch::equal(ab[i].value(), bb[i].value())) << ab[i].key();
  torch::optim::AdamW again(loaded->parameters(), torch::optim::AdamWOptions(1e-3));
  ASSERT_OK(LoadOptimizerState(path, &again));
  const auto pa = net->parameters(), pb = loaded->parameters();
  for (size_t i = 0; i < pa.size(); ++i) {
    const auto& sa = static_cast<torch::optim::AdamWParamState&>(
        *optimizer.state().at(c10::guts::to_string(pa[i].unsafeGetTensorImpl())));
    const auto& sb = static_cast<torch::optim::AdamWParamState&>(
        *again.state().at(c10::guts::to_string(pb[i].unsafeGetTensorImpl())));
    EXPECT_EQ(sa.step(), sb.step()) << i;
    EXPECT_TRUE(torch::equal(sa.exp_avg(), sb.exp_avg())) << i;
    EXPECT_TRUE(torch::equal(sa.exp_avg_sq(), sb.exp_avg_sq())) << i;
  }
  // One more step from each gives the same weights.
  for (auto* opt : {&optimizer, &again}) {
    opt->zero_grad();
    torch::Tensor loss = torch::zeros({});
    for (const auto& p : opt->param_groups()[0].params()) loss = loss + (p * p).sum();
    loss.backward();
    opt->step();
  }
  for (size_t i = 0; i < pa.size(); ++i) EXPECT_TRUE(torch::equal(pa[i], pb[i])) << i;
  // An optimizer over other parameters is refused, and left as it was.
  TemporalVelocityPredictor other(SmallModel(), 4, 22);
  std::vector<torch::Tensor> fewer = other->parameters();
  fewer.pop_back();
  torch::optim::AdamW mismatched(fewer, torch::optim::AdamWOptions(1e-3));
  EXPECT_THAT(LoadOptimizerState(path, &mismatched),
              StatusIs(absl::StatusCode::kDataLoss, HasSubstr("optimizer state for")));
  EXPECT_TRUE(mismatched.state().empty());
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

// An earlier build's checkpoint (a LibTorch archive of the meta's text, the model and the
// optimizer, as it was written) converts: the legacy reader loads it, and the new format saved
// from that loads the same weights.
TEST(CheckpointTest, LegacyArchivesConvert) {
  const ModelConfig model = SmallModel();
  torch::manual_seed(8);
  TemporalVelocityPredictor net(model, 4, 22);
  torch::optim::AdamW optimizer(net->parameters(), torch::optim::AdamWOptions(1e-3));
  CheckpointMeta meta = SmallMeta(model);
  const std::string legacy = TestDir() + "_legacy.pt";
  {
    torch::serialize::OutputArchive archive, weights, state;
    archive.write("meta", c10::IValue(ToTextProto(meta)));
    net->save(weights);
    archive.write("model", weights);
    optimizer.save(state);
    archive.write("optimizer", state);
    archive.save_to(legacy);
  }
  CheckpointMeta read;
  EXPECT_THAT(LoadCheckpoint(legacy, &read).status(),
              StatusIs(absl::StatusCode::kFailedPrecondition, HasSubstr("convert_checkpoint")));
  ASSERT_OK_AND_ASSIGN(TemporalVelocityPredictor old, LoadLegacyCheckpoint(legacy, &read));
  torch::optim::AdamW old_optimizer(old->parameters(), torch::optim::AdamWOptions(1e-3));
  ASSERT_OK(LoadLegacyOptimizerState(legacy, &old_optimizer));
  const std::string converted = TestDir() + "_converted.pt";
  ASSERT_OK(SaveCheckpoint(converted, read, old, &old_optimizer));
  ASSERT_OK_AND_ASSIGN(TemporalVelocityPredictor back, LoadCheckpoint(converted, &read));
  const auto a = net->parameters(), b = back->parameters();
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) EXPECT_TRUE(torch::equal(a[i], b[i])) << i;
}

TEST(CheckpointTest, BytesThatKeepTheChecksumValidReachTheParserAndGiveAStatus) {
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
  // Some land where the body's structure, the meta or a tensor's checks refuse them (most bytes
  // are weights and moments, and a changed finite value loads).
  EXPECT_GT(refused, 0);
}

TEST(CheckpointTest, NoNonFiniteTensorIsEverWritten) {
  const ModelConfig model = SmallModel();
  TemporalVelocityPredictor net(model, 4, 22);
  CheckpointMeta meta = SmallMeta(model);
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
