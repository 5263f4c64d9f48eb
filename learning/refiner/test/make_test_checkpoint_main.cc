// Writes a small random-weight checkpoint for the refiner example's test:
//   make_test_checkpoint OUT_PATH [--uncertainty] [--offline] [CLASS ...]
// with the detection classes it says it was trained on (none given: none recorded, car), with
// --uncertainty a covariance head (ModelConfig.uncertainty), and with --offline windows of
// 2 + 1 + 1 keyframes centred on their target (InputConfig.num_future_frames 1, min_frames 2).
#include <cstdio>
#include <string>
#include <vector>

#include "google/protobuf/text_format.h"
#include "learning/refiner/test/refiner_testing.h"

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr,
                 "usage: make_test_checkpoint OUT_PATH [--uncertainty] [--offline] [CLASS ...]\n");
    return 2;
  }
  bevel::learning::InputConfig input;
  bevel::learning::ModelConfig model;
  // The CPU-sized widths of the tests: a 25 x 25 BEV of 4 m cells, 16 x 16 crops of 1 m.
  const bool ok =
      google::protobuf::TextFormat::ParseFromString(
          "bev { extent_m: 100 cell_size_m: 4 } crop { size_cells: 16 cell_size_m: 1 }", &input) &&
      google::protobuf::TextFormat::ParseFromString(
          "bev_stem_channels: 8 bev_stage_channels: [8, 16] bev_blocks_per_stage: 1 "
          "bev_pool_cells: 2 bev_embed_dim: 16 crop_channels: [8, 16] "
          "crop_pool_cells: 2 crop_embed_dim: 16 box_embed_dim: 16 "
          "transformer_ffn_dim: 32 head_hidden_dim: 32",
          &model);
  if (!ok) return 1;
  std::vector<std::string> classes(argv + 2, argv + argc);
  while (!classes.empty() && classes.front().rfind("--", 0) == 0) {
    if (classes.front() == "--uncertainty") {
      model.set_uncertainty(true);
    } else if (classes.front() == "--offline") {
      input.set_num_future_frames(1);
      input.set_min_frames(2);
    } else {
      std::fprintf(stderr, "make_test_checkpoint: unknown flag %s\n", classes.front().c_str());
      return 2;
    }
    classes.erase(classes.begin());
  }
  const absl::Status s =
      bevel::refiner::testing::SaveRandomCheckpoint(argv[1], input, model, 1, classes);
  if (!s.ok()) {
    std::fprintf(stderr, "make_test_checkpoint: %s\n", std::string(s.message()).c_str());
    return 1;
  }
  return 0;
}
