// Compares two bevel checkpoints' weights and buffers, tensor by tensor:
//   compare_checkpoints A.pt B.pt TOLERANCE
// prints the largest absolute difference (and where), and exits 1 when it exceeds TOLERANCE or
// the two models differ in shape.
#include <torch/torch.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "learning/checkpoint.h"
#include "learning/model.h"

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: compare_checkpoints A.pt B.pt TOLERANCE\n");
    return 2;
  }
  bevel::learning::CheckpointMeta meta_a, meta_b;
  auto a = bevel::learning::LoadCheckpoint(argv[1], &meta_a);
  auto b = bevel::learning::LoadCheckpoint(argv[2], &meta_b);
  if (!a.ok() || !b.ok()) {
    std::fprintf(stderr, "compare_checkpoints: %s\n",
                 (!a.ok() ? a.status() : b.status()).ToString().c_str());
    return 2;
  }
  const double tolerance = std::atof(argv[3]);
  auto named_a = (*a)->named_parameters(), named_b = (*b)->named_parameters();
  auto buffers_a = (*a)->named_buffers(), buffers_b = (*b)->named_buffers();
  double worst = 0;
  std::string where;
  int differing = 0, total = 0;
  auto compare = [&](const auto& x, const auto& y) {
    for (const auto& item : x) {
      const torch::Tensor* other = y.find(item.key());
      if (other == nullptr || !other->sizes().equals(item.value().sizes())) {
        std::fprintf(stderr, "compare_checkpoints: %s differs in shape\n", item.key().c_str());
        std::exit(1);
      }
      ++total;
      const torch::Tensor mine = item.value();
      const torch::Tensor diff = (mine.to(torch::kFloat64) - other->to(torch::kFloat64)).abs();
      const double d = diff.max().item<double>();
      if (d > 0) ++differing;
      if (d > worst) {
        worst = d;
        where = item.key();
      }
    }
  };
  compare(named_a, named_b);
  compare(buffers_a, buffers_b);
  std::printf(
      "%d of %d tensors differ; largest difference %.3g (%s); epochs %d and %d, steps %lld "
      "and %lld\n",
      differing, total, worst, where.empty() ? "-" : where.c_str(), meta_a.epochs_done(),
      meta_b.epochs_done(), static_cast<long long>(meta_a.optimizer_steps()),
      static_cast<long long>(meta_b.optimizer_steps()));
  return worst <= tolerance ? 0 : 1;
}
