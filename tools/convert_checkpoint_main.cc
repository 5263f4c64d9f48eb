// Converts a checkpoint of an earlier bevel build (a LibTorch archive) into this build's format,
// with its optimizer state when it has one. Run it only on files you trust: reading such a file
// goes through LibTorch's parser, which aborts on some corrupt archives (the reason bevel no
// longer reads them anywhere else). The converted file is read back before this exits 0.
//   bazel run //tools:convert_checkpoint -- --in=OLD.pt --out=NEW.pt
#include <cstdio>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "absl/flags/flag.h"
#include "absl/strings/str_cat.h"
#include "base/cli.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "learning/checkpoint.h"
#include "learning/legacy_checkpoint.h"

ABSL_FLAG(std::string, in, "", "The earlier build's checkpoint (required; not changed).");
ABSL_FLAG(std::string, out, "", "Where the converted checkpoint goes (required; must not exist).");

namespace {

absl::Status Run() {
  const std::string in = bevel::ResolveUserPath(absl::GetFlag(FLAGS_in));
  const std::string out = bevel::ResolveUserPath(absl::GetFlag(FLAGS_out));
  if (absl::GetFlag(FLAGS_in).empty() || absl::GetFlag(FLAGS_out).empty()) {
    return absl::InvalidArgumentError("--in and --out are required");
  }
  if (bevel::FileExists(out)) {
    return absl::AlreadyExistsError(absl::StrCat(out, ": exists; --out must name a new file"));
  }
  bevel::learning::CheckpointMeta meta;
  BEVEL_ASSIGN_OR_RETURN(auto model, bevel::learning::LoadLegacyCheckpoint(in, &meta));
  // The optimizer over what the trainer trains (learning/trainer.cc): the unfrozen parameters.
  model->Freeze(
      std::vector<std::string>(meta.train().freeze().begin(), meta.train().freeze().end()));
  std::vector<torch::Tensor> trainable;
  for (torch::Tensor& p : model->parameters()) {
    if (p.requires_grad()) trainable.push_back(p);
  }
  torch::optim::AdamW optimizer(trainable, torch::optim::AdamWOptions(1e-3));
  const absl::Status state = bevel::learning::LoadLegacyOptimizerState(in, &optimizer);
  if (!state.ok()) {
    std::fprintf(stderr, "no optimizer state converted (%s): the new file resumes no training\n",
                 std::string(state.message()).c_str());
  }
  BEVEL_RETURN_IF_ERROR(
      bevel::learning::SaveCheckpoint(out, meta, model, state.ok() ? &optimizer : nullptr));
  bevel::learning::CheckpointMeta again;
  BEVEL_RETURN_IF_ERROR(bevel::learning::LoadCheckpoint(out, &again).status());
  std::printf("wrote %s (%d epochs done%s)\n", out.c_str(), meta.epochs_done(),
              state.ok() ? ", with its optimizer state" : "");
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  bevel::InitProgram(argc, argv,
                     "Converts an earlier bevel checkpoint (a LibTorch archive) to this build's "
                     "format.\nUsage: convert_checkpoint --in=OLD.pt --out=NEW.pt");
  return bevel::ExitWith(Run());
}
