#include "learning/batch.h"

#include "base/parallel.h"

#include <cstring>
#include <memory>
#include <unordered_map>

#include "absl/strings/str_cat.h"

namespace bevel::learning {

namespace {

// make(i, rasterizer) for every i in [0, n), one crop rasterizer per thread.
template <typename Make>
std::vector<Sample> MakeInParallel(const WindowDataset& data, size_t n, int threads, Make make) {
  std::vector<Sample> out(n);
  const bev::BevConfig grid = data.crop_grid();
  std::vector<std::unique_ptr<bev::BevRasterizer>> rasterizers;
  const int count = std::max(1, threads);
  for (int t = 0; t < count; ++t) rasterizers.push_back(std::make_unique<bev::BevRasterizer>(grid));
  ParallelForWorkers(n, count,
                     [&](size_t i, int worker) { out[i] = make(i, rasterizers[worker].get()); });
  return out;
}

}  // namespace

std::vector<Sample> MakeSamples(const WindowDataset& data, const std::vector<size_t>& indices,
                                const estimation::BoxNoise& noise, int threads) {
  return MakeInParallel(data, indices.size(), threads, [&](size_t i, bev::BevRasterizer* r) {
    return data.MakeSample(indices[i], noise, r);
  });
}

std::vector<Sample> MakeSamplesFromTracks(const WindowDataset& data,
                                          const std::vector<size_t>& indices,
                                          const std::vector<estimation::Track>& tracks,
                                          int threads) {
  return MakeInParallel(data, indices.size(), threads, [&](size_t i, bev::BevRasterizer* r) {
    return data.MakeSampleFromTrack(indices[i], tracks[indices[i]], r);
  });
}

torch::Tensor PaddingMask(const std::vector<Sample>& samples, int64_t t_count) {
  bool padded = false;
  for (const Sample& s : samples) padded = padded || s.valid_frames < t_count;
  if (!padded) return {};
  const int64_t batch = static_cast<int64_t>(samples.size());
  torch::Tensor mask = torch::zeros({batch, t_count}, torch::kBool);
  bool* pad = mask.data_ptr<bool>();
  for (int64_t b = 0; b < batch; ++b) {
    // Own frames [front, front + valid_frames); the rest is padding.
    const int64_t front = t_count - samples[b].valid_frames - samples[b].pad_back;
    for (int64_t k = 0; k < t_count; ++k) {
      pad[b * t_count + k] = k < front || k >= front + samples[b].valid_frames;
    }
  }
  return mask;
}

absl::StatusOr<Batch> Collate(const WindowDataset& data, const ModelConfig& model,
                              const std::vector<Sample>& samples) {
  for (const Sample& s : samples) {
    if (!s.status.ok()) return s.status;
    if (s.keyframes.size() != static_cast<size_t>(data.num_frames()) || s.valid_frames < 1) {
      return absl::InternalError(absl::StrCat("Collate: window ", s.index, " has ",
                                              s.keyframes.size(), " frames (", s.valid_frames,
                                              " its own); the model takes ", data.num_frames()));
    }
  }
  const int64_t batch = static_cast<int64_t>(samples.size());
  const int64_t t_count = data.num_frames();
  const int64_t channels = data.channels();
  Batch out;
  if (model.use_bev()) {
    std::unordered_map<int32_t, int64_t> row_of;
    std::vector<int32_t> rows;
    out.inputs.bev_index = torch::empty({batch, t_count}, torch::kInt64);
    int64_t* index = out.inputs.bev_index.data_ptr<int64_t>();
    for (int64_t b = 0; b < batch; ++b) {
      for (int64_t k = 0; k < t_count; ++k) {
        const int32_t kf = samples[b].keyframes[k];
        auto [it, inserted] = row_of.emplace(kf, static_cast<int64_t>(rows.size()));
        if (inserted) rows.push_back(kf);
        index[b * t_count + k] = it->second;
      }
    }
    const int64_t cells = data.bev_cells();
    out.inputs.bev =
        torch::empty({static_cast<int64_t>(rows.size()), channels, cells, cells}, torch::kFloat32);
    const size_t plane = static_cast<size_t>(channels * cells * cells);
    float* dst = out.inputs.bev.data_ptr<float>();
    for (size_t r = 0; r < rows.size(); ++r) {
      absl::StatusOr<std::shared_ptr<const Keyframe>> kf = data.GetKeyframe(rows[r]);
      if (!kf.ok()) return kf.status();
      std::memcpy(dst + r * plane, (*kf)->bev.data(), plane * sizeof(float));
    }
  }
  if (model.use_crop()) {
    const int64_t s = data.crop_cells();
    out.inputs.crops = torch::empty({batch, t_count, channels, s, s}, torch::kFloat32);
    const size_t size = static_cast<size_t>(t_count * channels * s * s);
    float* dst = out.inputs.crops.data_ptr<float>();
    for (int64_t b = 0; b < batch; ++b) {
      std::memcpy(dst + b * size, samples[b].crops.data(), size * sizeof(float));
    }
  }
  out.inputs.boxes = torch::empty({batch, t_count, kBoxFeatures}, torch::kFloat32);
  out.targets = torch::empty({batch, 2}, torch::kFloat32);
  float* boxes = out.inputs.boxes.data_ptr<float>();
  float* targets = out.targets.data_ptr<float>();
  out.inputs.padding = PaddingMask(samples, t_count);
  for (int64_t b = 0; b < batch; ++b) {
    std::memcpy(boxes + b * t_count * kBoxFeatures, samples[b].boxes.data(),
                t_count * kBoxFeatures * sizeof(float));
    targets[2 * b] = samples[b].target[0];
    targets[2 * b + 1] = samples[b].target[1];
  }
  return out;
}

}  // namespace bevel::learning
