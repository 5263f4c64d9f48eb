// Writes the checkpoint fuzzer's seeds (corpus/checkpoint_fuzzer) into --out: checkpoints of a
// tiny model (a few thousand parameters, so that a mutation is cheap to load), with and without
// the optimizer's state, one whose meta describes another model than its weights, and one
// without the header (which the loader must refuse). The NaN cases are
// learning/test:checkpoint_test's.
//   bazel run //tests/fuzz:checkpoint_corpus -- --out=$PWD/tests/fuzz/corpus/checkpoint_fuzzer
#include <cstdio>
#include <string>

#include <torch/torch.h>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/status_macros.h"
#include "base/textproto.h"
#include "learning/checkpoint.h"
#include "learning/learning_config.h"
#include "learning/model.h"
#include "perception/bev/bev_rasterizer.h"

ABSL_FLAG(std::string, out, "", "Directory the seeds are written to.");

namespace {

using bevel::learning::CheckpointMeta;

constexpr size_t kHeaderBytes = 28;

absl::StatusOr<CheckpointMeta> TinyMeta() {
  CheckpointMeta meta;
  BEVEL_RETURN_IF_ERROR(bevel::ParseTextProto(
      R"pb(
        model {
          bev_stem_channels: 2
          bev_stage_channels: [ 2 ]
          bev_blocks_per_stage: 1
          bev_pool_cells: 1
          bev_embed_dim: 2
          crop_channels: [ 2 ]
          crop_pool_cells: 1
          crop_embed_dim: 2
          box_embed_dim: 4
          transformer_layers: 1
          transformer_heads: 1
          transformer_ffn_dim: 4
          head_hidden_dim: 4
        }
        input {
          num_frames: 2
          bev { extent_m: 16 cell_size_m: 2 num_height_bins: 2 }
          crop { size_cells: 4 cell_size_m: 1 }
        }
        epochs_done: 1
      )pb",
      "tiny meta", &meta));
  BEVEL_RETURN_IF_ERROR(bevel::learning::ResolveModelConfig(meta.mutable_model()));
  BEVEL_RETURN_IF_ERROR(bevel::learning::ResolveInputConfig(meta.mutable_input()));
  for (int c = 0; c < bevel::bev::NumChannels(meta.input().bev()); ++c) {
    meta.mutable_normalization()->mutable_bev()->add_mean(0.5);
    meta.mutable_normalization()->mutable_bev()->add_std(2);
  }
  return meta;
}

absl::Status Write(const std::string& dir) {
  torch::manual_seed(1);
  BEVEL_ASSIGN_OR_RETURN(const CheckpointMeta meta, TinyMeta());
  bevel::learning::TemporalVelocityPredictor model(meta.model(), meta.input().num_frames(),
                                                   meta.normalization().bev().mean_size());
  std::printf("tiny model: %lld parameters\n",
              static_cast<long long>(bevel::learning::CountParameters(*model)));
  BEVEL_RETURN_IF_ERROR(
      bevel::learning::SaveCheckpoint(dir + "/model-only.pt", meta, model, nullptr));
  // One step, so that the optimizer has state.
  torch::optim::AdamW optimizer(model->parameters());
  torch::Tensor loss;
  for (const torch::Tensor& p : model->parameters()) {
    loss = loss.defined() ? loss + p.sum() : p.sum();
  }
  loss.backward();
  optimizer.step();
  BEVEL_RETURN_IF_ERROR(
      bevel::learning::SaveCheckpoint(dir + "/with-optimizer.pt", meta, model, &optimizer));
  BEVEL_ASSIGN_OR_RETURN(const std::string bytes,
                         bevel::ReadFileToString(dir + "/with-optimizer.pt"));
  // The meta of a wider model over the tiny one's weights.
  CheckpointMeta other = meta;
  other.mutable_model()->set_head_hidden_dim(6);
  BEVEL_RETURN_IF_ERROR(
      bevel::learning::SaveCheckpoint(dir + "/other-meta.pt", other, model, nullptr));
  // Without the header.
  BEVEL_RETURN_IF_ERROR(
      bevel::WriteFileAtomically(dir + "/no-header.pt", bytes.substr(kHeaderBytes)));
  return absl::OkStatus();
}

}  // namespace

int main(int argc, char** argv) {
  absl::ParseCommandLine(argc, argv);
  const std::string out = absl::GetFlag(FLAGS_out);
  if (out.empty()) {
    std::fprintf(stderr, "--out is required\n");
    return 2;
  }
  const absl::Status s = Write(out);
  if (!s.ok()) {
    std::fprintf(stderr, "%s\n", s.ToString().c_str());
    return 1;
  }
  return 0;
}
