// The catalogue's persisted artefacts (issue 29, family 2): a checkpoint with one flipped byte,
// one whose archive was altered with its file checksum made valid again, one truncated, one
// whose meta describes a model too large to build, the refiner given a corrupted checkpoint, and
// a BEV cache file with flipped bytes: each a DataLoss naming the file, never an abort.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/fnv.h"
#include "base/status_macros.h"
#include "bevel/refiner.h"
#include "experiments/pipeline.h"
#include "gtest/gtest.h"
#include "learning/checkpoint.h"
#include "learning/learning_config.h"
#include "learning/model.h"
#include "learning/window_dataset.h"
#include "tests/catalogue/catalogue.h"

namespace bevel::catalogue {
namespace {

using C = absl::StatusCode;
constexpr size_t kHeaderBytes = 28;

// A valid checkpoint at <dir>/c.pt changed by `change` (its bytes in, the file's bytes out).
std::string Changed(const std::string& dir, std::string (*change)(const std::string&)) {
  const std::string path = dir + "/c.pt";
  EXPECT_TRUE(SaveTestCheckpoint(path).ok());
  const std::string bytes = *ReadFileToString(path);
  EXPECT_TRUE(WriteFileAtomically(path, change(bytes)).ok());
  return path;
}

absl::Status Load(const std::string& path) {
  learning::CheckpointMeta meta;
  return learning::LoadCheckpoint(path, &meta).status();
}

// `body` framed as a checkpoint file, its checksum valid (computed here independently).
std::string Frame(const std::string& body) {
  Fnv1a64 hash;
  hash.Mix(body.data(), body.size());
  return absl::StrCat("BEVELCKPT2\n", absl::Hex(hash.value(), absl::kZeroPad16), "\n", body);
}

// A small model after one AdamW step, saved with its optimizer at <dir>/c.pt, then its body
// changed by `change` and the file framed again with a valid checksum: what a writer that did
// not check, or a deliberate edit, would leave.
absl::StatusOr<std::string> Recrafted(const std::string& dir,
                                      void (*change)(learning::CheckpointFile*)) {
  const std::string path = dir + "/c.pt";
  const learning::CheckpointMeta meta = TestCheckpointMeta();
  learning::TemporalVelocityPredictor net(meta.model(), kTestCheckpointFrames,
                                          kTestCheckpointChannels);
  torch::optim::AdamW optimizer(net->parameters(), torch::optim::AdamWOptions(1e-3));
  torch::Tensor loss = torch::zeros({});
  for (const auto& p : net->parameters()) loss = loss + p.sum();
  loss.backward();
  optimizer.step();
  BEVEL_RETURN_IF_ERROR(learning::SaveCheckpoint(path, meta, net, &optimizer));
  learning::CheckpointFile file;
  if (!file.ParseFromString(ReadFileToString(path)->substr(kHeaderBytes))) {
    return absl::InternalError("no parse");
  }
  change(&file);
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(path, Frame(file.SerializeAsString())));
  return path;
}

// A NaN as the first value of a stored float32 tensor.
void PoisonFirstValue(learning::StoredTensor* t) {
  const float nan = std::nanf("");
  t->mutable_data()->replace(0, sizeof(float), reinterpret_cast<const char*>(&nan), sizeof(float));
}
void NanExpAvgSq(learning::CheckpointFile* f) {
  PoisonFirstValue(f->mutable_optimizer(0)->mutable_exp_avg_sq());
}
void NanWeight(learning::CheckpointFile* f) { PoisonFirstValue(f->mutable_tensors(0)); }

// The trainer's --resume: the model, then the optimizer's state into an AdamW over it.
absl::Status Resume(const std::string& path) {
  learning::CheckpointMeta meta;
  BEVEL_ASSIGN_OR_RETURN(auto model, learning::LoadCheckpoint(path, &meta));
  torch::optim::AdamW optimizer(model->parameters(), torch::optim::AdamWOptions(1e-3));
  return learning::LoadOptimizerState(path, &optimizer);
}

// 16 checkpoints, each with one random bit flipped (2 of 16 aborted inside torch::jit before):
// each must be DataLoss naming the file; the first one that is not is the error.
absl::Status SixteenBitFlips(const std::string& dir) {
  const std::string path = dir + "/c.pt";
  BEVEL_RETURN_IF_ERROR(SaveTestCheckpoint(path));
  const std::string good = *ReadFileToString(path);
  std::mt19937_64 rng(29);
  for (int i = 0; i < 16; ++i) {
    std::string bytes = good;
    const size_t at = rng() % bytes.size();
    bytes[at] = static_cast<char>(bytes[at] ^ (1 << (rng() % 8)));
    BEVEL_RETURN_IF_ERROR(WriteFileAtomically(path, bytes));
    const absl::Status s = Load(path);
    if (s.code() != absl::StatusCode::kDataLoss) {
      return absl::InternalError(absl::StrCat("flip ", i, " at byte ", at, ": ", s.ToString()));
    }
  }
  return absl::DataLossError(absl::StrCat(path, ": 16 flips, 16 DataLoss errors"));
}

std::string FlipInTheMiddle(const std::string& b) {
  std::string out = b;
  out[b.size() / 2] = static_cast<char>(~out[b.size() / 2]);
  return out;
}

// The body's first 40 bytes (the meta's field tags and lengths) changed and the file checksum
// recomputed: the parser and the meta's checks must answer.
std::string FlipWithAValidChecksum(const std::string& b) {
  std::string payload = b.substr(kHeaderBytes);
  for (size_t i = 0; i < 40 && i < payload.size(); ++i) payload[i] = '\xff';
  Fnv1a64 hash;
  hash.Mix(payload.data(), payload.size());
  return absl::StrCat("BEVELCKPT2\n", absl::Hex(hash.value(), absl::kZeroPad16), "\n", payload);
}

std::string Truncated(const std::string& b) { return b.substr(0, b.size() * 2 / 3); }

// A checkpoint written with valid checksums whose meta describes a model of 1.9e12 values
// (and weights of the default one): a loader that built what the meta says would ask for 7 TB.
absl::Status SaveForgedMeta(const std::string& path) {
  learning::CheckpointMeta meta = TestCheckpointMeta();
  learning::TemporalVelocityPredictor net(meta.model(), kTestCheckpointFrames,
                                          kTestCheckpointChannels);
  meta.mutable_model()->set_transformer_ffn_dim(1 << 30);
  return learning::SaveCheckpoint(path, meta, net, nullptr);
}

// The tiny synthetic dataset's training windows with their BEVs cached in <dir>/cache: built
// once (which writes the cache), then `spoil` applied to the first cache file, then built again.
absl::Status BuildWithSpoiltCache(const std::string& dir, void (*spoil)(std::string*)) {
  const std::string config_path = dir + "/c.textproto";
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(
      config_path,
      absl::StrCat("data { dataroot: \"", TinySynthetic(),
                   "\" version: \"v1.0-synthetic-tiny\" synthetic_preset: \"\" }\n"
                   "windows { split_file: \"splits.textproto\" }\n"
                   "input { bev { extent_m: 40 cell_size_m: 2 } crop { size_cells: 16 } "
                   "bev_cache_dir: \"",
                   dir, "/cache\" }\n",
                   "model { bev_stage_channels: [8, 8] crop_channels: [8, 8] }\n")));
  BEVEL_ASSIGN_OR_RETURN(experiments::ExperimentConfig config,
                         experiments::LoadExperimentConfig(config_path, ""));
  BEVEL_ASSIGN_OR_RETURN(experiments::DataAndWindows data,
                         experiments::LoadDataAndWindows(&config, 0));
  const auto build = [&] {
    return learning::WindowDataset::Build(*data.nusc,
                                          experiments::WindowsOf(data.index, config.train_split()),
                                          config.input(), config.model(), 1)
        .status();
  };
  BEVEL_RETURN_IF_ERROR(build());
  std::vector<std::string> files;
  for (const auto& entry : std::filesystem::directory_iterator(dir + "/cache")) {
    files.push_back(entry.path().string());
  }
  if (files.empty()) return absl::InternalError("no BEV cache file was written");
  std::sort(files.begin(), files.end());
  std::string bytes = *ReadFileToString(files[0]);
  spoil(&bytes);
  BEVEL_RETURN_IF_ERROR(WriteFileAtomically(files[0], bytes));
  return build();
}

// 64 bytes flipped in the middle of the file, as in the issue (they gave a NaN normalization).
void Flip64(std::string* b) {
  for (size_t i = b->size() / 2; i < b->size() / 2 + 64 && i < b->size(); ++i) {
    (*b)[i] = static_cast<char>(~(*b)[i]);
  }
}

std::vector<Case> ArtefactCases() {
  return {
      Case{"artefacts",
           "a checkpoint with one flipped byte",
           [](const std::string& dir) { return Load(Changed(dir, FlipInTheMiddle)); },
           C::kDataLoss,
           {"c.pt", "corrupted", "checksum"}},
      Case{"artefacts",
           "a checkpoint's body altered, its file checksum made valid again",
           [](const std::string& dir) { return Load(Changed(dir, FlipWithAValidChecksum)); },
           C::kDataLoss,
           {"c.pt"}},
      Case{"artefacts",
           "a truncated checkpoint",
           [](const std::string& dir) { return Load(Changed(dir, Truncated)); },
           C::kDataLoss,
           {"c.pt", "checksum"}},
      Case{"artefacts",
           "the online refiner given a corrupted checkpoint",
           [](const std::string& dir) {
             return bevel::refiner::Refiner::Create(Changed(dir, FlipInTheMiddle), {}).status();
           },
           C::kDataLoss,
           {"c.pt", "corrupted"}},
      Case{"artefacts",
           "a checkpoint whose meta describes a model of 1.9 trillion values, its checksums valid",
           [](const std::string& dir) -> absl::Status {
             BEVEL_RETURN_IF_ERROR(SaveForgedMeta(dir + "/forged.pt"));
             return Load(dir + "/forged.pt");
           },
           C::kDataLoss,
           {"forged.pt", "corrupted", "ModelConfig.max_parameters"}},
      Case{"artefacts",
           "16 checkpoints with one random bit flipped each",
           SixteenBitFlips,
           C::kDataLoss,
           {"c.pt", "16 DataLoss"}},
      Case{"artefacts",
           "train --resume from a checkpoint with a NaN in the optimizer's exp_avg_sq",
           [](const std::string& dir) -> absl::Status {
             BEVEL_ASSIGN_OR_RETURN(const std::string path, Recrafted(dir, NanExpAvgSq));
             return Resume(path);
           },
           C::kDataLoss,
           {"c.pt", "exp_avg_sq of parameter 0", "non-finite"}},
      Case{"artefacts",
           "a checkpoint with a NaN weight given to the online refiner",
           [](const std::string& dir) -> absl::Status {
             BEVEL_ASSIGN_OR_RETURN(const std::string path, Recrafted(dir, NanWeight));
             return bevel::refiner::Refiner::Create(path, {}).status();
           },
           C::kDataLoss,
           {"c.pt", "tensor", "non-finite"}},
      Case{"artefacts",
           "an epoch checkpoint with NaN weights is never written",
           [](const std::string& dir) -> absl::Status {
             const learning::CheckpointMeta meta = TestCheckpointMeta();
             learning::TemporalVelocityPredictor net(meta.model(), kTestCheckpointFrames,
                                                     kTestCheckpointChannels);
             {
               torch::NoGradGuard no_grad;
               net->parameters()[3].view(-1)[7] = std::nan("");
             }
             const absl::Status s = learning::SaveCheckpoint(dir + "/epoch.pt", meta, net, nullptr);
             if (FileExists(dir + "/epoch.pt")) return absl::InternalError("it was written");
             return s;
           },
           C::kFailedPrecondition,
           {"epoch.pt", "not written", "non-finite"}},
      Case{"artefacts",
           "a BEV cache file with 64 flipped bytes",
           [](const std::string& dir) { return BuildWithSpoiltCache(dir, Flip64); },
           C::kDataLoss,
           {"/cache/", ".bevc", "checksum"}},
  };
}

TEST(ArtefactsCatalogue, CorruptedArtefactsAreDataLossNeverAnAbort) {
  const std::vector<Case> cases = ArtefactCases();
  RunCases(cases, "artefact");
  EXPECT_EQ(cases.size(), 10u);
}

}  // namespace
}  // namespace bevel::catalogue
