// The checkpoints of earlier bevel builds (LibTorch archives, "BEVELCKPT1" or no header), read
// through LibTorch's serialization. Only //tools:convert_checkpoint links this: LibTorch's zip
// reader and TorchScript parser abort on some corrupt archives (the checkpoint fuzzer found a
// SEGV in torch::jit::ScriptTypeParser), so nothing else reads a file this way.
#include "learning/legacy_checkpoint.h"

#include <cstdint>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/fnv.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "learning/checkpoint.h"

namespace bevel::learning {
namespace {

// A checkpoint file is this header, then LibTorch's archive: the FNV-1a of the archive's bytes
// is checked before LibTorch parses any of them (its parser aborts on some corruptions).
constexpr char kMagic[] = "BEVELCKPT1\n";  // the header of version 1
constexpr size_t kMagicBytes = sizeof(kMagic) - 1;
constexpr size_t kHeaderBytes = kMagicBytes + 17;  // 16 hex digits and '\n'
// Far above any model bevel trains (the paper's is tens of MB); a larger file is not one.
constexpr uintmax_t kMaxCheckpointBytes = uintmax_t{4} << 30;

std::string Hex64(uint64_t v) { return absl::StrCat(absl::Hex(v, absl::kZeroPad16)); }

// The archive's bytes of the checkpoint file at `path`, its checksum verified.
absl::StatusOr<std::string> ArchiveBytes(const std::string& path) {
  if (!FileExists(path)) return absl::NotFoundError(absl::StrCat(path, ": no such checkpoint"));
  std::error_code error;
  const uintmax_t size = std::filesystem::file_size(path, error);
  if (error) return absl::DataLossError(absl::StrCat(path, ": not a file: ", error.message()));
  if (size > kMaxCheckpointBytes) {
    return absl::ResourceExhaustedError(absl::StrCat(
        path, ": ", size, " bytes; a checkpoint is at most ", kMaxCheckpointBytes, " bytes"));
  }
  absl::StatusOr<std::string> bytes = ReadFileToString(path);
  if (!bytes.ok()) return bytes.status();
  if (bytes->compare(0, kMagicBytes, kMagic) != 0) {
    std::fprintf(stderr, "%s: written before checkpoint files carried a checksum; not verified\n",
                 path.c_str());
    return bytes;
  }
  if (bytes->size() < kHeaderBytes || (*bytes)[kHeaderBytes - 1] != '\n') {
    return absl::DataLossError(absl::StrCat(path, ": corrupted: a truncated checkpoint header"));
  }
  const std::string stored = bytes->substr(kMagicBytes, 16);
  Fnv1a64 hash;
  hash.Mix(bytes->data() + kHeaderBytes, bytes->size() - kHeaderBytes);
  if (Hex64(hash.value()) != stored) {
    return absl::DataLossError(absl::StrCat(path, ": corrupted: the file's checksum is ",
                                            Hex64(hash.value()), ", its header says ", stored));
  }
  return bytes->substr(kHeaderBytes);
}

absl::Status LoadArchive(const std::string& path, torch::serialize::InputArchive* archive) {
  absl::StatusOr<std::string> bytes = ArchiveBytes(path);
  if (!bytes.ok()) return bytes.status();
  try {
    std::istringstream in(*bytes);
    archive->load_from(in);
  } catch (const std::exception& e) {  // c10::Error, and what the pickler throws
    return absl::DataLossError(absl::StrCat(path, ": not a readable checkpoint: ", e.what()));
  }
  return absl::OkStatus();
}

// The name of the first tensor of `named` with a non-finite value, or "".
template <typename Named>
std::string FirstNonFinite(const Named& named, const std::string& prefix) {
  torch::NoGradGuard no_grad;
  for (const auto& item : named) {
    const torch::Tensor& t = item.value();
    if (t.defined() && t.is_floating_point() && !torch::isfinite(t).all().item<bool>()) {
      return absl::StrCat(prefix, item.key());
    }
  }
  return "";
}

// The model's first non-finite parameter or buffer, or "".
std::string NonFiniteTensor(TemporalVelocityPredictor& model) {
  std::string name = FirstNonFinite(model->named_parameters(), "");
  return name.empty() ? FirstNonFinite(model->named_buffers(), "") : name;
}

// The optimizer state's first non-finite moment, or "" (AdamW, as learning/trainer.cc uses).
std::string NonFiniteState(torch::optim::Optimizer& optimizer) {
  torch::NoGradGuard no_grad;
  for (const auto& [key, state] : optimizer.state()) {
    const auto* adamw = dynamic_cast<const torch::optim::AdamWParamState*>(state.get());
    if (adamw == nullptr) continue;
    const std::pair<const char*, torch::Tensor> moments[] = {
        {"exp_avg", adamw->exp_avg()},
        {"exp_avg_sq", adamw->exp_avg_sq()},
        {"max_exp_avg_sq", adamw->max_exp_avg_sq()}};
    for (const auto& [name, t] : moments) {
      if (t.defined() && !torch::isfinite(t).all().item<bool>()) {
        return absl::StrCat("the optimizer's ", name);
      }
    }
  }
  return "";
}

absl::StatusOr<CheckpointMeta> MetaOf(const std::string& path,
                                      torch::serialize::InputArchive& archive) {
  c10::IValue value;
  if (!archive.try_read("meta", value) || !value.isString()) {
    return absl::DataLossError(absl::StrCat(path, ": checkpoint has no meta record"));
  }
  CheckpointMeta meta;
  absl::Status s = ParseTextProto(value.toStringRef(), absl::StrCat(path, ":meta"), &meta);
  // Inside a checkpoint, a meta that does not parse is a corrupted file, not a user's typo.
  if (!s.ok()) return absl::DataLossError(s.message());
  return meta;
}

// FNV-1a over the meta text and every parameter and buffer (name, then raw bytes): a corrupted
// tensor in a checkpoint is an error at load, not a model that quietly predicts NaN.
std::string ContentChecksum(const std::string& meta_text, TemporalVelocityPredictor& model) {
  Fnv1a64 hash;
  hash.Mix(meta_text.data(), meta_text.size());
  auto tensors = [&](const auto& named) {
    for (const auto& item : named) {
      hash.Mix(item.key().data(), item.key().size());
      const torch::Tensor t = item.value().detach().to(torch::kCPU).contiguous();
      hash.Mix(t.data_ptr(), t.numel() * t.element_size());
    }
  };
  torch::NoGradGuard no_grad;
  tensors(model->named_parameters());
  tensors(model->named_buffers());
  return absl::StrCat(absl::Hex(hash.value(), absl::kZeroPad16));
}

}  // namespace

absl::StatusOr<TemporalVelocityPredictor> LoadLegacyCheckpoint(const std::string& path,
                                                               CheckpointMeta* meta) {
  torch::serialize::InputArchive archive;
  absl::Status s = LoadArchive(path, &archive);
  if (!s.ok()) return s;
  auto m = MetaOf(path, archive);
  if (!m.ok()) return m.status();
  *meta = *std::move(m);
  BEVEL_RETURN_IF_ERROR(CheckMetaDescribesAModel(path, *meta));
  try {
    TemporalVelocityPredictor model(meta->model(), meta->input().num_frames(),
                                    meta->normalization().bev().mean_size());
    torch::serialize::InputArchive weights;
    archive.read("model", weights);
    model->load(weights);
    const std::string bad = NonFiniteTensor(model);
    if (!bad.empty()) {
      return absl::DataLossError(absl::StrCat(path, ": tensor ", bad, " holds a non-finite value"));
    }
    c10::IValue stored;
    if (!archive.try_read("checksum", stored) || !stored.isString()) {
      std::fprintf(stderr, "%s: written before checkpoints carried a checksum; not verified\n",
                   path.c_str());
      return model;
    }
    c10::IValue meta_text;
    archive.read("meta", meta_text);
    const std::string computed = ContentChecksum(meta_text.toStringRef(), model);
    if (computed != stored.toStringRef()) {
      return absl::DataLossError(absl::StrCat(path,
                                              ": corrupted: the checksum of its meta and "
                                              "weights is ",
                                              computed, ", the checkpoint says ",
                                              stored.toStringRef()));
    }
    return model;
  } catch (const c10::Error& e) {
    return absl::DataLossError(absl::StrCat(path,
                                            ": weights do not match the model its meta "
                                            "describes: ",
                                            e.what_without_backtrace()));
  } catch (const std::exception& e) {
    return absl::DataLossError(absl::StrCat(path, ": unreadable weights: ", e.what()));
  }
}

absl::Status LoadLegacyOptimizerState(const std::string& path, torch::optim::Optimizer* optimizer) {
  torch::serialize::InputArchive archive;
  absl::Status s = LoadArchive(path, &archive);
  if (!s.ok()) return s;
  try {
    torch::serialize::InputArchive state;
    archive.read("optimizer", state);
    optimizer->load(state);
  } catch (const std::exception& e) {
    return absl::DataLossError(absl::StrCat(path, ": optimizer state unreadable: ", e.what()));
  }
  const std::string bad = NonFiniteState(*optimizer);
  if (!bad.empty()) {
    return absl::DataLossError(absl::StrCat(path, ": ", bad, " holds a non-finite value"));
  }
  return absl::OkStatus();
}

}  // namespace bevel::learning
