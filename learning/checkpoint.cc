#include "learning/checkpoint.h"

#include <cmath>

#include <cstdint>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/fnv.h"
#include "base/status_macros.h"
#include "learning/learning_config.h"
#include "perception/bev/bev_rasterizer.h"

namespace bevel::learning {
namespace {

// A checkpoint file is this header, then a CheckpointFile (learning.proto): the FNV-1a of the
// body's bytes is checked before protobuf parses them, and every tensor is checked against the
// model its meta describes before a value is copied.
constexpr char kMagic[] = "BEVELCKPT2\n";
// Earlier bevel checkpoints: LibTorch archives, with (1) or without this header.
constexpr char kLegacyMagic[] = "BEVELCKPT1\n";
constexpr size_t kMagicBytes = sizeof(kMagic) - 1;
constexpr size_t kHeaderBytes = kMagicBytes + 17;  // 16 hex digits and '\n'
// Protobuf parses at most 2 GiB; the paper's model and its AdamW state are about 54 MB.
constexpr uintmax_t kMaxCheckpointBytes = (uintmax_t{2} << 30) - 1;

std::string Hex64(uint64_t v) { return absl::StrCat(absl::Hex(v, absl::kZeroPad16)); }

std::string Framed(const std::string& body) {
  Fnv1a64 hash;
  hash.Mix(body.data(), body.size());
  return absl::StrCat(kMagic, Hex64(hash.value()), "\n", body);
}

// The checkpoint file at `path`, its checksum verified, parsed.
absl::StatusOr<CheckpointFile> ReadCheckpointFile(const std::string& path) {
  if (!FileExists(path)) return absl::NotFoundError(absl::StrCat(path, ": no such checkpoint"));
  BEVEL_ASSIGN_OR_RETURN(
      const std::string bytes,
      ReadFileToString(path, kMaxCheckpointBytes, "a checkpoint's most, protobuf's 2 GiB"));
  if (bytes.compare(0, kMagicBytes, kLegacyMagic) == 0 || bytes.compare(0, 4, "PK\x03\x04") == 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        path,
        ": a checkpoint of an earlier bevel (a LibTorch archive), which this build no longer "
        "reads: LibTorch's parser aborts on some corrupt archives. If you trust the file, convert "
        "it: bazel run //tools:convert_checkpoint -- --in=",
        path, " --out=NEW.pt"));
  }
  if (bytes.compare(0, kMagicBytes, kMagic) != 0) {
    return absl::DataLossError(absl::StrCat(path, ": not a bevel checkpoint (no header)"));
  }
  if (bytes.size() < kHeaderBytes || bytes[kHeaderBytes - 1] != '\n') {
    return absl::DataLossError(absl::StrCat(path, ": corrupted: a truncated checkpoint header"));
  }
  const std::string stored = bytes.substr(kMagicBytes, 16);
  Fnv1a64 hash;
  hash.Mix(bytes.data() + kHeaderBytes, bytes.size() - kHeaderBytes);
  if (Hex64(hash.value()) != stored) {
    return absl::DataLossError(absl::StrCat(path, ": corrupted: the file's checksum is ",
                                            Hex64(hash.value()), ", its header says ", stored));
  }
  CheckpointFile file;
  if (!file.ParseFromArray(bytes.data() + kHeaderBytes,
                           static_cast<int>(bytes.size() - kHeaderBytes))) {
    return absl::DataLossError(absl::StrCat(path, ": corrupted: the body does not parse"));
  }
  return file;
}

absl::StatusOr<StoredTensor> ToStored(const std::string& name, const torch::Tensor& tensor) {
  const torch::Tensor t = tensor.detach().to(torch::kCPU).contiguous();
  StoredTensor out;
  out.set_name(name);
  for (const int64_t d : t.sizes()) out.add_shape(d);
  if (t.scalar_type() == torch::kFloat) {
    out.set_dtype(StoredTensor::FLOAT32);
  } else if (t.scalar_type() == torch::kLong) {
    out.set_dtype(StoredTensor::INT64);
  } else {
    return absl::InternalError(absl::StrCat("tensor ", name, " has dtype ",
                                            c10::toString(t.scalar_type()),
                                            "; a checkpoint holds float32 and int64"));
  }
  out.set_data(static_cast<const char*>(t.data_ptr()), t.numel() * t.element_size());
  return out;
}

// Copies `stored` into `into` (a contiguous CPU tensor), after checking that it is the tensor
// `name` of `into`'s dtype and shape, every value finite. DataLoss naming the file and `label`
// (the tensor, as a user would find it).
absl::Status FromStored(const std::string& path, const StoredTensor& stored,
                        const std::string& name, const std::string& label, torch::Tensor& into) {
  auto bad = [&](const std::string& what) {
    return absl::DataLossError(absl::StrCat(path, ": ", label, ": ", what));
  };
  if (stored.name() != name) return bad(absl::StrCat("the file has \"", stored.name(), "\" here"));
  const bool is_float = into.scalar_type() == torch::kFloat;
  if (!(is_float ? stored.dtype() == StoredTensor::FLOAT32
                 : stored.dtype() == StoredTensor::INT64)) {
    return bad(absl::StrCat("dtype ", StoredTensor::DType_Name(stored.dtype()), ", the model's is ",
                            c10::toString(into.scalar_type())));
  }
  if (std::vector<int64_t>(stored.shape().begin(), stored.shape().end()) != into.sizes().vec()) {
    return bad(absl::StrCat("shape does not match the model's ", c10::str(into.sizes())));
  }
  const size_t bytes = static_cast<size_t>(into.numel()) * into.element_size();
  if (stored.data().size() != bytes) {
    return bad(absl::StrCat(stored.data().size(), " bytes, the shape needs ", bytes));
  }
  torch::NoGradGuard no_grad;
  std::memcpy(into.data_ptr(), stored.data().data(), bytes);
  if (is_float && !torch::isfinite(into).all().item<bool>()) {
    return bad("holds a non-finite value");
  }
  return absl::OkStatus();
}

// The model's parameters, then its buffers, as the file stores them.
std::vector<std::pair<std::string, torch::Tensor>> ModelTensors(TemporalVelocityPredictor& model) {
  std::vector<std::pair<std::string, torch::Tensor>> out;
  for (const auto& item : model->named_parameters()) out.emplace_back(item.key(), item.value());
  for (const auto& item : model->named_buffers()) out.emplace_back(item.key(), item.value());
  return out;
}

// The name of the first of `tensors` with a non-finite value, or "".
std::string FirstNonFinite(const std::vector<std::pair<std::string, torch::Tensor>>& tensors) {
  torch::NoGradGuard no_grad;
  for (const auto& [name, t] : tensors) {
    if (t.defined() && t.is_floating_point() && !torch::isfinite(t).all().item<bool>()) {
      return name;
    }
  }
  return "";
}

// The optimizer's parameters, in the order the file stores their states.
std::vector<torch::Tensor> OptimizerParams(torch::optim::Optimizer& optimizer) {
  std::vector<torch::Tensor> out;
  for (const auto& group : optimizer.param_groups()) {
    for (const torch::Tensor& p : group.params()) out.push_back(p);
  }
  return out;
}

torch::optim::AdamWParamState* AdamWStateOf(torch::optim::Optimizer& optimizer,
                                            const torch::Tensor& p) {
  const auto it = optimizer.state().find(c10::guts::to_string(p.unsafeGetTensorImpl()));
  if (it == optimizer.state().end()) return nullptr;
  return dynamic_cast<torch::optim::AdamWParamState*>(it->second.get());
}

// The optimizer's AdamW states (learning/trainer.cc's optimizer), or an error naming the first
// non-finite moment.
absl::Status StoreOptimizer(const std::string& path, torch::optim::Optimizer& optimizer,
                            CheckpointFile* file) {
  file->set_has_optimizer(true);
  const std::vector<torch::Tensor> params = OptimizerParams(optimizer);
  for (size_t i = 0; i < params.size(); ++i) {
    StoredAdamWState& out = *file->add_optimizer();
    const torch::optim::AdamWParamState* state = AdamWStateOf(optimizer, params[i]);
    out.set_present(state != nullptr);
    if (state == nullptr) continue;
    out.set_step(state->step());
    const std::pair<const char*, torch::Tensor> moments[] = {
        {"exp_avg", state->exp_avg()},
        {"exp_avg_sq", state->exp_avg_sq()},
        {"max_exp_avg_sq", state->max_exp_avg_sq()}};
    StoredTensor* slots[] = {out.mutable_exp_avg(), out.mutable_exp_avg_sq(),
                             out.mutable_max_exp_avg_sq()};
    for (int m = 0; m < 3; ++m) {
      const torch::Tensor& t = moments[m].second;
      if (!t.defined() && m == 2) {  // no amsgrad
        out.clear_max_exp_avg_sq();
        continue;
      }
      if (!torch::isfinite(t).all().item<bool>()) {
        return absl::FailedPreconditionError(
            absl::StrCat(path, ": not written: the optimizer's ", moments[m].first,
                         " of parameter ", i, " holds a non-finite value (the training diverged)"));
      }
      BEVEL_ASSIGN_OR_RETURN(*slots[m], ToStored(moments[m].first, t));
    }
  }
  return absl::OkStatus();
}

// Moment `name` of parameter `i` (`p`) from the file, checked as FromStored checks a weight.
absl::StatusOr<torch::Tensor> MomentFrom(const std::string& path, const StoredTensor& stored,
                                         const std::string& name, size_t i,
                                         const torch::Tensor& p) {
  torch::Tensor t = torch::empty_like(p, torch::MemoryFormat::Contiguous).detach();
  BEVEL_RETURN_IF_ERROR(FromStored(path, stored, name,
                                   absl::StrCat("the optimizer's ", name, " of parameter ", i), t));
  return t;
}

}  // namespace

absl::Status CheckMetaDescribesAModel(const std::string& path, const CheckpointMeta& meta) {
  InputConfig input = meta.input();
  ModelConfig model = meta.model();
  absl::Status s = ResolveInputConfig(&input);
  if (s.ok()) s = ResolveModelConfig(&model);
  if (s.ok()) s = CheckModelFitsInput(model, input);
  if (s.ok() && meta.normalization().bev().mean_size() != bev::NumChannels(input.bev())) {
    s = absl::InvalidArgumentError(
        absl::StrCat("normalization.bev has ", meta.normalization().bev().mean_size(),
                     " means for ", bev::NumChannels(input.bev()), " BEV channels"));
  }
  if (s.ok() && !(meta.covariance_scale() > 0 && std::isfinite(meta.covariance_scale()))) {
    s = absl::InvalidArgumentError(
        absl::StrCat("covariance_scale is ", meta.covariance_scale(), " (must be finite and > 0)"));
  }
  if (s.ok() && !(meta.velocity_dof() == 0 ||
                  (meta.velocity_dof() > 2 && std::isfinite(meta.velocity_dof())))) {
    s = absl::InvalidArgumentError(
        absl::StrCat("velocity_dof is ", meta.velocity_dof(), " (must be 0 or finite and > 2)"));
  }
  if (s.ok()) return s;
  return absl::DataLossError(absl::StrCat(
      path, ": corrupted: its meta describes no model this build makes: ", s.message()));
}

absl::Status SaveCheckpoint(const std::string& path, const CheckpointMeta& meta,
                            TemporalVelocityPredictor& model, torch::optim::Optimizer* optimizer) {
  const auto tensors = ModelTensors(model);
  const std::string bad = FirstNonFinite(tensors);
  if (!bad.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        path, ": not written: ", bad, " holds a non-finite value (the training diverged)"));
  }
  CheckpointFile file;
  *file.mutable_meta() = meta;
  for (const auto& [name, t] : tensors) {
    BEVEL_ASSIGN_OR_RETURN(*file.add_tensors(), ToStored(name, t));
  }
  if (optimizer != nullptr) BEVEL_RETURN_IF_ERROR(StoreOptimizer(path, *optimizer, &file));
  std::string body;
  if (!file.SerializeToString(&body)) {
    return absl::InternalError(absl::StrCat(path, ": the checkpoint does not serialize"));
  }
  return WriteFileAtomically(path, Framed(body));
}

absl::StatusOr<CheckpointMeta> ReadCheckpointMeta(const std::string& path) {
  BEVEL_ASSIGN_OR_RETURN(CheckpointFile file, ReadCheckpointFile(path));
  return std::move(*file.mutable_meta());
}

absl::StatusOr<TemporalVelocityPredictor> LoadCheckpoint(const std::string& path,
                                                         CheckpointMeta* meta) {
  BEVEL_ASSIGN_OR_RETURN(const CheckpointFile file, ReadCheckpointFile(path));
  BEVEL_RETURN_IF_ERROR(CheckMetaDescribesAModel(path, file.meta()));
  *meta = file.meta();
  TemporalVelocityPredictor model(meta->model(), meta->input().num_frames(),
                                  meta->normalization().bev().mean_size());
  const auto tensors = ModelTensors(model);
  if (static_cast<size_t>(file.tensors_size()) != tensors.size()) {
    return absl::DataLossError(absl::StrCat(path, ": ", file.tensors_size(),
                                            " tensors, the model its meta describes has ",
                                            tensors.size()));
  }
  for (size_t i = 0; i < tensors.size(); ++i) {
    torch::Tensor into = tensors[i].second;
    BEVEL_RETURN_IF_ERROR(FromStored(path, file.tensors(static_cast<int>(i)), tensors[i].first,
                                     absl::StrCat("tensor ", tensors[i].first), into));
  }
  return model;
}

absl::Status LoadOptimizerState(const std::string& path, torch::optim::Optimizer* optimizer) {
  BEVEL_ASSIGN_OR_RETURN(const CheckpointFile file, ReadCheckpointFile(path));
  if (!file.has_optimizer()) {
    return absl::DataLossError(absl::StrCat(path, ": the checkpoint holds no optimizer state"));
  }
  const std::vector<torch::Tensor> params = OptimizerParams(*optimizer);
  if (static_cast<size_t>(file.optimizer_size()) != params.size()) {
    return absl::DataLossError(absl::StrCat(path, ": optimizer state for ", file.optimizer_size(),
                                            " parameters, the optimizer has ", params.size()));
  }
  // Read whole before the optimizer changes: a bad state leaves it as it was.
  std::vector<std::unique_ptr<torch::optim::AdamWParamState>> states(params.size());
  for (size_t i = 0; i < params.size(); ++i) {
    const StoredAdamWState& stored = file.optimizer(static_cast<int>(i));
    if (!stored.present()) continue;
    if (stored.step() < 0) {
      return absl::DataLossError(
          absl::StrCat(path, ": the optimizer's step of parameter ", i, " is ", stored.step()));
    }
    auto state = std::make_unique<torch::optim::AdamWParamState>();
    state->step(stored.step());
    BEVEL_ASSIGN_OR_RETURN(torch::Tensor exp_avg,
                           MomentFrom(path, stored.exp_avg(), "exp_avg", i, params[i]));
    BEVEL_ASSIGN_OR_RETURN(torch::Tensor exp_avg_sq,
                           MomentFrom(path, stored.exp_avg_sq(), "exp_avg_sq", i, params[i]));
    state->exp_avg(exp_avg);
    state->exp_avg_sq(exp_avg_sq);
    if (stored.has_max_exp_avg_sq()) {
      BEVEL_ASSIGN_OR_RETURN(torch::Tensor max_sq, MomentFrom(path, stored.max_exp_avg_sq(),
                                                              "max_exp_avg_sq", i, params[i]));
      state->max_exp_avg_sq(max_sq);
    }
    states[i] = std::move(state);
  }
  for (size_t i = 0; i < params.size(); ++i) {
    const std::string key = c10::guts::to_string(params[i].unsafeGetTensorImpl());
    if (states[i]) {
      optimizer->state()[key] = std::move(states[i]);
    } else {
      optimizer->state().erase(key);
    }
  }
  return absl::OkStatus();
}

}  // namespace bevel::learning
