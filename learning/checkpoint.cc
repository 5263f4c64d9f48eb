#include "learning/checkpoint.h"

#include <cstdio>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/fnv.h"
#include "base/textproto.h"

namespace bevel::learning {
namespace {

absl::Status LoadArchive(const std::string& path, torch::serialize::InputArchive* archive) {
  if (!FileExists(path)) return absl::NotFoundError(absl::StrCat(path, ": no such checkpoint"));
  try {
    archive->load_from(path);
  } catch (const c10::Error& e) {
    return absl::DataLossError(
        absl::StrCat(path, ": not a readable checkpoint: ", e.what_without_backtrace()));
  }
  return absl::OkStatus();
}

absl::StatusOr<CheckpointMeta> MetaOf(const std::string& path,
                                      torch::serialize::InputArchive& archive) {
  c10::IValue value;
  if (!archive.try_read("meta", value) || !value.isString()) {
    return absl::DataLossError(absl::StrCat(path, ": checkpoint has no meta record"));
  }
  CheckpointMeta meta;
  absl::Status s = ParseTextProto(value.toStringRef(), absl::StrCat(path, ":meta"), &meta);
  if (!s.ok()) return s;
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

absl::Status SaveCheckpoint(const std::string& path, const CheckpointMeta& meta,
                            TemporalVelocityPredictor& model, torch::optim::Optimizer* optimizer) {
  std::ostringstream bytes;
  try {
    torch::serialize::OutputArchive archive;
    const std::string meta_text = ToTextProto(meta);
    archive.write("meta", c10::IValue(meta_text));
    archive.write("checksum", c10::IValue(ContentChecksum(meta_text, model)));
    torch::serialize::OutputArchive weights;
    model->save(weights);
    archive.write("model", weights);
    if (optimizer != nullptr) {
      torch::serialize::OutputArchive state;
      optimizer->save(state);
      archive.write("optimizer", state);
    }
    archive.save_to(bytes);
  } catch (const c10::Error& e) {
    return absl::InternalError(
        absl::StrCat(path, ": serializing the checkpoint failed: ", e.what_without_backtrace()));
  }
  return WriteFileAtomically(path, bytes.str());
}

absl::StatusOr<CheckpointMeta> ReadCheckpointMeta(const std::string& path) {
  torch::serialize::InputArchive archive;
  absl::Status s = LoadArchive(path, &archive);
  if (!s.ok()) return s;
  return MetaOf(path, archive);
}

absl::StatusOr<TemporalVelocityPredictor> LoadCheckpoint(const std::string& path,
                                                         CheckpointMeta* meta) {
  torch::serialize::InputArchive archive;
  absl::Status s = LoadArchive(path, &archive);
  if (!s.ok()) return s;
  auto m = MetaOf(path, archive);
  if (!m.ok()) return m.status();
  *meta = *std::move(m);
  try {
    TemporalVelocityPredictor model(meta->model(), meta->input().num_frames(),
                                    meta->normalization().bev().mean_size());
    torch::serialize::InputArchive weights;
    archive.read("model", weights);
    model->load(weights);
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
  }
}

absl::Status LoadOptimizerState(const std::string& path, torch::optim::Optimizer* optimizer) {
  torch::serialize::InputArchive archive;
  absl::Status s = LoadArchive(path, &archive);
  if (!s.ok()) return s;
  try {
    torch::serialize::InputArchive state;
    archive.read("optimizer", state);
    optimizer->load(state);
  } catch (const c10::Error& e) {
    return absl::DataLossError(
        absl::StrCat(path, ": optimizer state unreadable: ", e.what_without_backtrace()));
  }
  return absl::OkStatus();
}

}  // namespace bevel::learning
