#include "learning/window_dataset.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <map>
#include <mutex>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/parallel.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/sweeps.h"
#include "datasets/nuscenes/windows.h"
#include "estimation/estimators.h"
#include "estimation/lidar_estimators.h"
#include "learning/learning_config.h"
#include "perception/bev/bev_cache.h"

namespace bevel::learning {
namespace {

// Running mean and variance in double precision (Welford would do; sums suffice here).
struct Moments {
  std::vector<double> sum, sum_sq;
  int64_t n = 0;
  explicit Moments(int dims) : sum(dims), sum_sq(dims) {}
  void Add(const float* x) {
    for (size_t d = 0; d < sum.size(); ++d) {
      sum[d] += x[d];
      sum_sq[d] += static_cast<double>(x[d]) * x[d];
    }
    ++n;
  }
  void Write(google::protobuf::RepeatedField<double>* mean,
             google::protobuf::RepeatedField<double>* std) const {
    for (size_t d = 0; d < sum.size(); ++d) {
      const double m = n ? sum[d] / n : 0.0;
      const double var = n ? std::max(0.0, sum_sq[d] / n - m * m) : 1.0;
      mean->Add(m);
      std->Add(var > 1e-12 ? std::sqrt(var) : 1.0);
    }
  }
};

// The cache files' key: a hash of the BEV config and the file format's version, so that another
// grid or an older build's files (version 1 had no checksum) are never read.
std::string BevCacheKey(const bev::BevConfig& bev) {
  return absl::StrCat(
      absl::Hex(std::hash<std::string>()(bev.SerializeAsString()), absl::kZeroPad16), "_v",
      bev::kSparseHalfVersion);
}

}  // namespace

uint64_t EpochNoiseSeed(uint64_t base_seed, int epoch) {
  // splitmix64 of (base, epoch): decorrelated streams, never the evaluation seed itself.
  uint64_t z =
      base_seed * 0x9E3779B97F4A7C15ull + static_cast<uint64_t>(epoch + 1) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

std::vector<float> BoxFeatures(const estimation::Track& noisy, double min_dt_s) {
  const size_t t_count = noisy.size();
  std::vector<float> f(t_count * 10);
  for (size_t k = 0; k < t_count; ++k) {
    const size_t a = k == 0 ? 0 : k - 1, b = k == 0 ? std::min<size_t>(1, t_count - 1) : k;
    double dt = estimation::SecondsBetween(noisy[a], noisy[b]);
    if (!(dt >= min_dt_s)) dt = min_dt_s;
    const estimation::BoxState& box = noisy[k].box;
    float* row = &f[k * 10];
    row[0] = static_cast<float>(box.x);
    row[1] = static_cast<float>(box.y);
    row[2] = static_cast<float>(box.z);
    row[3] = static_cast<float>(box.l);
    row[4] = static_cast<float>(box.w);
    row[5] = static_cast<float>(box.h);
    row[6] = static_cast<float>(box.yaw);
    row[7] = static_cast<float>(dt);
    row[8] = static_cast<float>((noisy[b].box.x - noisy[a].box.x) / dt);
    row[9] = static_cast<float>((noisy[b].box.y - noisy[a].box.y) / dt);
  }
  return f;
}

void TileCropPoints(std::vector<float> xyzi, double range_m, Keyframe* kf) {
  size_t n = 0;
  for (size_t i = 0; i < xyzi.size() / 4; ++i) {
    if (std::abs(xyzi[4 * i]) > range_m || std::abs(xyzi[4 * i + 1]) > range_m) continue;
    std::copy_n(&xyzi[4 * i], 4, &xyzi[4 * n++]);
  }
  xyzi.resize(4 * n);
  double min_x = 0, min_y = 0, max_x = 0, max_y = 0;
  for (size_t i = 0; i < n; ++i) {
    min_x = std::min<double>(min_x, xyzi[4 * i]);
    max_x = std::max<double>(max_x, xyzi[4 * i]);
    min_y = std::min<double>(min_y, xyzi[4 * i + 1]);
    max_y = std::max<double>(max_y, xyzi[4 * i + 1]);
  }
  const double tile = Keyframe::kCropTileM;
  kf->tile_origin_x = min_x;
  kf->tile_origin_y = min_y;
  kf->tile_rows = static_cast<int>((max_x - min_x) / tile) + 1;
  kf->tile_cols = static_cast<int>((max_y - min_y) / tile) + 1;
  const size_t tiles = static_cast<size_t>(kf->tile_rows) * kf->tile_cols;
  std::vector<uint32_t> tile_of(n);
  kf->tile_begin.assign(tiles + 1, 0);
  for (size_t i = 0; i < n; ++i) {
    const int r = static_cast<int>((xyzi[4 * i] - min_x) / tile);
    const int c = static_cast<int>((xyzi[4 * i + 1] - min_y) / tile);
    tile_of[i] = static_cast<uint32_t>(std::min(r, kf->tile_rows - 1) * kf->tile_cols +
                                       std::min(c, kf->tile_cols - 1));
    ++kf->tile_begin[tile_of[i] + 1];
  }
  for (size_t t = 0; t < tiles; ++t) kf->tile_begin[t + 1] += kf->tile_begin[t];
  std::vector<uint32_t> next(kf->tile_begin.begin(), kf->tile_begin.end() - 1);
  kf->crop_points.resize(xyzi.size());
  for (size_t i = 0; i < n; ++i) {
    std::copy_n(&xyzi[4 * i], 4, &kf->crop_points[4 * static_cast<size_t>(next[tile_of[i]]++)]);
  }
}

void Keyframe::SpansNear(double x, double y, double radius_m,
                         std::vector<bev::PointSpan>* out) const {
  if (tile_rows == 0) return;
  auto clamp_index = [](double v, int n) {
    return std::max(0, std::min(n - 1, static_cast<int>(std::floor(v))));
  };
  const int r0 = clamp_index((x - radius_m - tile_origin_x) / kCropTileM, tile_rows);
  const int r1 = clamp_index((x + radius_m - tile_origin_x) / kCropTileM, tile_rows);
  const int c0 = clamp_index((y - radius_m - tile_origin_y) / kCropTileM, tile_cols);
  const int c1 = clamp_index((y + radius_m - tile_origin_y) / kCropTileM, tile_cols);
  for (int r = r0; r <= r1; ++r) {
    const size_t begin = tile_begin[r * tile_cols + c0], end = tile_begin[r * tile_cols + c1 + 1];
    if (end > begin) out->push_back({crop_points.data() + 4 * begin, end - begin});
  }
}

WindowDataset::WindowDataset(const InputConfig& input, const ModelConfig& model)
    : input_(input), model_(model) {
  channels_ = bev::NumChannels(input.bev());
  bev_cells_ = bev::BevCells(input.bev());
  crop_cells_ = input.crop().size_cells();
}

absl::StatusOr<std::unique_ptr<WindowDataset>> WindowDataset::Build(
    const nuscenes::NuScenes& nusc, const std::vector<const nuscenes::Window*>& windows,
    const InputConfig& input, const ModelConfig& model, int num_threads,
    const ProgressFn& progress) {
  return Build(
      nusc, windows,
      [&](size_t i) {
        return estimation::GroundTruthTrack(nusc, *windows[i], input.reference_channel());
      },
      nullptr, input, model, num_threads, progress);
}

absl::StatusOr<std::unique_ptr<WindowDataset>> WindowDataset::Build(
    const nuscenes::NuScenes& nusc, const std::vector<estimation::WindowTracks>& windows,
    const InputConfig& input, const ModelConfig& model, int num_threads,
    const ProgressFn& progress) {
  std::vector<const nuscenes::Window*> pointers;
  for (const estimation::WindowTracks& w : windows) pointers.push_back(w.window);
  return Build(
      nusc, pointers,
      [&](size_t i) -> absl::StatusOr<estimation::Track> { return windows[i].truth; },
      [&](size_t i) -> std::optional<estimation::Track> {
        if (!windows[i].given_input) return std::nullopt;
        return windows[i].input;
      },
      input, model, num_threads, progress);
}

absl::StatusOr<std::unique_ptr<WindowDataset>> WindowDataset::Build(
    const nuscenes::NuScenes& nusc, const std::vector<const nuscenes::Window*>& windows,
    const std::function<absl::StatusOr<estimation::Track>(size_t)>& truth_of,
    const std::function<std::optional<estimation::Track>(size_t)>& given_input_of,
    const InputConfig& input, const ModelConfig& model, int num_threads,
    const ProgressFn& progress) {
  std::unique_ptr<WindowDataset> data(new WindowDataset(input, model));
  const std::string& channel = input.reference_channel();
  std::map<int32_t, int32_t> keyframe_of_sample;
  std::vector<geometry::RigidTransform> global_from_ego;

  for (size_t i = 0; i < windows.size(); ++i) {
    const nuscenes::Window* w = windows[i];
    if (w->frames_size() > input.num_frames() || w->frames_size() < MinFrames(input)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "window ", w->id(), " has ", w->frames_size(), " frames; InputConfig.num_frames is ",
          input.num_frames(), " and min_frames ", MinFrames(input)));
    }
    // A window may have fewer frames on either side of its target than the model (PadFrames
    // keeps the target in place), never more; an online model takes causal windows only.
    const int target = nuscenes::TargetFrameOf(*w);
    const int future = w->frames_size() - 1 - target;
    const int max_past = input.num_frames() - 1 - input.num_future_frames();
    if (future > input.num_future_frames() || target > max_past) {
      return absl::InvalidArgumentError(absl::StrCat(
          "window ", w->id(), " has ", target, " frames before its target and ", future,
          " after; the model takes at most ", max_past, " and ", input.num_future_frames(),
          " (InputConfig.num_future_frames; an online model takes causal windows)"));
    }
    DatasetWindow dw;
    dw.window = *w;
    auto truth = truth_of(i);
    if (!truth.ok()) return truth.status();
    dw.truth = *std::move(truth);
    if (given_input_of) dw.given_input = given_input_of(i);
    if (dw.given_input && dw.given_input->size() != static_cast<size_t>(w->frames_size())) {
      return absl::InvalidArgumentError(absl::StrCat("window ", w->id(), ": its given input has ",
                                                     dw.given_input->size(), " boxes for ",
                                                     w->frames_size(), " frames"));
    }
    dw.label = Eigen::Vector2d(w->label_vx_mps(), w->label_vy_mps());
    for (const nuscenes::WindowFrame& f : w->frames()) {
      auto token = nuscenes::Token::Parse(f.sample_token());
      if (!token.ok()) return token.status();
      const int32_t sample = nusc.FindSample(*token);
      const int32_t sd =
          sample == nuscenes::kNone ? nuscenes::kNone : nusc.SampleDataOf(sample, channel);
      if (sd == nuscenes::kNone) {
        return absl::NotFoundError(absl::StrCat("window ", w->id(), ": sample ", f.sample_token(),
                                                " has no ", channel, " sample_data"));
      }
      auto [it, inserted] =
          keyframe_of_sample.emplace(sample, static_cast<int32_t>(data->keyframes_->size()));
      if (inserted) {
        Keyframe kf;
        kf.sample = sample;
        data->keyframes_->push_back(std::move(kf));
        global_from_ego.push_back(nuscenes::GlobalFromEgo(nusc, nusc.sample_data()[sd]));
      }
      DatasetFrame frame;
      frame.keyframe = it->second;
      dw.frames.push_back(frame);
    }
    std::vector<geometry::RigidTransform> poses;
    for (const DatasetFrame& frame : dw.frames) poses.push_back(global_from_ego[frame.keyframe]);
    SetFrameTransforms(poses, &dw.frames, nuscenes::TargetFrameOf(*w));
    data->windows_.push_back(std::move(dw));
  }

  // Each keyframe once: its full BEV and its crop-sweep points, both in its ego frame. When
  // streamed, they are read here only to check every file (and to fill the BEV cache).
  if (!input.bev_cache_dir().empty()) {
    absl::Status s = MakeDirectories(input.bev_cache_dir());
    if (!s.ok()) return s;
  }
  data->nusc_ = &nusc;
  data->bev_key_ = BevCacheKey(input.bev());
  const size_t total = data->keyframes_->size();
  std::vector<absl::Status> status(total);
  std::atomic<size_t> done{0};
  std::mutex progress_mutex;
  ParallelFor(total, std::max(1, num_threads), [&](size_t i) {
    Keyframe kf;
    status[i] = data->LoadKeyframe(static_cast<int32_t>(i), &kf);
    if (!status[i].ok()) return;
    if (!data->streamed()) (*data->keyframes_)[i] = std::move(kf);
    const size_t d = ++done;
    if (progress && (d % 16 == 0 || d == total)) {
      std::lock_guard<std::mutex> lock(progress_mutex);
      progress(d, total);
    }
  });
  for (const absl::Status& s : status) {
    if (!s.ok()) return s;
  }
  return data;
}

absl::StatusOr<std::pair<size_t, size_t>> WindowDataset::FillBevCache(
    const nuscenes::NuScenes& nusc, const std::vector<const nuscenes::Window*>& windows,
    const InputConfig& input, const ModelConfig& model, int shard, int num_shards, int num_threads,
    const ProgressFn& progress) {
  if (input.bev_cache_dir().empty()) {
    return absl::InvalidArgumentError(
        "sharded preparation fills the BEV cache: InputConfig.bev_cache_dir must be set");
  }
  if (num_shards < 1 || shard < 0 || shard >= num_shards) {
    return absl::InvalidArgumentError(
        absl::StrCat("shard ", shard, " of ", num_shards, ": it must be in [0, num_shards)"));
  }
  // The keyframes as Build numbers them: samples in the order the windows' frames name them.
  std::unique_ptr<WindowDataset> data(new WindowDataset(input, model));
  data->nusc_ = &nusc;
  data->bev_key_ = BevCacheKey(input.bev());
  std::map<int32_t, int32_t> seen;
  for (const nuscenes::Window* w : windows) {
    for (const nuscenes::WindowFrame& f : w->frames()) {
      BEVEL_ASSIGN_OR_RETURN(const nuscenes::Token token, nuscenes::Token::Parse(f.sample_token()));
      const int32_t sample = nusc.FindSample(token);
      if (sample == nuscenes::kNone) {
        return absl::NotFoundError(absl::StrCat("window ", w->id(), ": sample ", f.sample_token(),
                                                " is not in the dataset"));
      }
      if (seen.emplace(sample, static_cast<int32_t>(data->keyframes_->size())).second) {
        Keyframe kf;
        kf.sample = sample;
        data->keyframes_->push_back(std::move(kf));
      }
    }
  }
  BEVEL_RETURN_IF_ERROR(MakeDirectories(input.bev_cache_dir()));
  std::vector<int32_t> mine;
  for (size_t k = shard; k < data->keyframes_->size(); k += num_shards) {
    mine.push_back(static_cast<int32_t>(k));
  }
  std::vector<absl::Status> status(mine.size());
  std::atomic<size_t> done{0};
  std::mutex progress_mutex;
  ParallelFor(mine.size(), std::max(1, num_threads), [&](size_t i) {
    Keyframe kf;
    status[i] = data->LoadKeyframe(mine[i], &kf);  // writes the cache file when it is missing
    const size_t d = ++done;
    if (progress && (d % 16 == 0 || d == mine.size())) {
      std::lock_guard<std::mutex> lock(progress_mutex);
      progress(d, mine.size());
    }
  });
  for (const absl::Status& s : status) BEVEL_RETURN_IF_ERROR(s);
  return std::make_pair(mine.size(), data->keyframes_->size());
}

absl::Status WindowDataset::LoadKeyframe(int32_t k, Keyframe* kf) const {
  const nuscenes::NuScenes& nusc = *nusc_;
  kf->sample = (*keyframes_)[k].sample;
  // Scratch is cheap next to reading ten sweeps.
  bev::BevRasterizer rasterizer(input_.bev());
  nuscenes::SweepOptions options;
  options.channel = input_.reference_channel();
  options.frame = nuscenes::SweepFrame::kReferenceEgo;
  options.nsweeps = input_.bev().nsweeps();
  options.point_file_limit = PointFileLimitOf(input_);
  bev::BevImage image;
  const std::string cache_path =
      input_.bev_cache_dir().empty()
          ? ""
          : absl::StrCat(input_.bev_cache_dir(), "/", nusc.samples()[kf->sample].token.ToString(),
                         "_", bev_key_, ".bevc");
  bool cached = false;
  if (!cache_path.empty() && FileExists(cache_path)) {
    auto bytes = ReadFileToString(cache_path);
    absl::Status s =
        bytes.ok() ? bev::DecodeSparseHalf(*bytes, cache_path, &image) : bytes.status();
    if (s.ok() && image.data.size() != static_cast<size_t>(channels_) * bev_cells_ * bev_cells_) {
      s = absl::DataLossError(absl::StrCat(cache_path, ": cached BEV has the wrong shape"));
    }
    if (!s.ok()) return s;
    cached = true;
  }
  if (!cached) {
    auto cloud = nuscenes::AccumulateSweeps(nusc, kf->sample, options);
    if (!cloud.ok()) return cloud.status();
    rasterizer.Rasterize(cloud->xyzi.data(), cloud->size(), 4, &image);
    if (!cache_path.empty()) {
      const std::string encoded = bev::EncodeSparseHalf(image);
      absl::Status s = WriteFileAtomically(cache_path, encoded);
      if (!s.ok()) return s;
      // Train on exactly what a later run reads back.
      bev::DecodeSparseHalf(encoded, cache_path, &image).IgnoreError();
    }
  }
  if (streamed() && normalized_) {
    absl::Status s = bev::Normalize(normalization_.bev(), &image);
    if (!s.ok()) return s;
  }
  kf->bev = std::move(image.data);
  options.nsweeps = input_.crop().nsweeps();
  auto cloud = nuscenes::AccumulateSweeps(nusc, kf->sample, options);
  if (!cloud.ok()) return cloud.status();
  SetKeyframePoints(model_, input_, *std::move(cloud), kf);
  return absl::OkStatus();
}

void SetFrameTransforms(const std::vector<geometry::RigidTransform>& global_from_ego,
                        std::vector<DatasetFrame>* frames, int target) {
  // Planar transform from the target keyframe's ego frame to each frame's.
  const geometry::RigidTransform& target_pose =
      target < 0 ? global_from_ego.back() : global_from_ego[target];
  for (size_t k = 0; k < frames->size(); ++k) {
    const geometry::RigidTransform k_from_target = global_from_ego[k].inverse() * target_pose;
    DatasetFrame& frame = (*frames)[k];
    frame.theta_rad = k_from_target.yaw();
    frame.tx_m = k_from_target.translation().x();
    frame.ty_m = k_from_target.translation().y();
  }
}

void SetKeyframePoints(const ModelConfig& model, const InputConfig& input,
                       nuscenes::PointCloud cloud, Keyframe* kf) {
  kf->prior_xyz.clear();
  if (model.prior() == ModelConfig::LIDAR_REFIT_KALMAN) {
    for (size_t p = 0; p < cloud.size(); ++p) {
      if (!cloud.time_lag_s.empty() && cloud.time_lag_s[p] >= estimation::kKeyframeSweepLagS) {
        continue;
      }
      kf->prior_xyz.insert(kf->prior_xyz.end(), {cloud.x(p), cloud.y(p), cloud.z(p)});
    }
  }
  TileCropPoints(std::move(cloud.xyzi), input.crop_point_range_m(), kf);
}

size_t WindowDataset::keyframes_held() const {
  std::lock_guard<std::mutex> lock(cache_mutex_);
  return cache_.size();
}

size_t WindowDataset::keyframe_bytes_held() const {
  std::lock_guard<std::mutex> lock(cache_mutex_);
  return cache_bytes_;
}

absl::StatusOr<std::shared_ptr<const Keyframe>> WindowDataset::GetKeyframe(int32_t k) const {
  if (k < 0 || static_cast<size_t>(k) >= keyframes_->size()) {
    return absl::OutOfRangeError(
        absl::StrCat("keyframe ", k, " of a dataset of ", keyframes_->size()));
  }
  // In memory: a pointer that owns nothing.
  if (!streamed()) return std::shared_ptr<const Keyframe>(keyframes_, &(*keyframes_)[k]);
  {
    std::lock_guard<std::mutex> lock(cache_mutex_);
    auto it = cache_.find(k);
    if (it != cache_.end()) {
      recency_.splice(recency_.begin(), recency_, it->second.position);
      return it->second.keyframe;
    }
  }
  // Loaded outside the lock, so that threads load different keyframes at once; two threads
  // that want the same one both load it and the first keeps its copy.
  auto loaded = std::make_shared<Keyframe>();
  BEVEL_RETURN_IF_ERROR(LoadKeyframe(k, loaded.get()));
  auto bytes_of = [](const Keyframe& kf) {
    return (kf.bev.size() + kf.crop_points.size() + kf.tile_begin.size() + kf.prior_xyz.size()) *
           sizeof(float);
  };
  std::lock_guard<std::mutex> lock(cache_mutex_);
  auto it = cache_.find(k);
  if (it != cache_.end()) return it->second.keyframe;
  recency_.push_front(k);
  cache_[k] = Cached{loaded, recency_.begin()};
  cache_bytes_ += bytes_of(*loaded);
  const size_t budget = static_cast<size_t>(input_.keyframe_memory_mib()) << 20;
  // Samples still holding an evicted keyframe keep it alive until they are done with it.
  while (cache_bytes_ > budget && recency_.size() > 1) {
    const int32_t oldest = recency_.back();
    recency_.pop_back();
    cache_bytes_ -= bytes_of(*cache_[oldest].keyframe);
    cache_.erase(oldest);
  }
  return std::shared_ptr<const Keyframe>(std::move(loaded));
}

namespace {

// The prior of a noisy track (ModelConfig.prior); the LiDAR prior reads the frames' keyframe
// sweeps.
Eigen::Vector2d PriorOf(const InputConfig& input, const ModelConfig& model,
                        const std::vector<const Keyframe*>& keyframes,
                        const std::vector<DatasetFrame>& frames, const estimation::Track& noisy,
                        int target) {
  const size_t at = estimation::TargetIndex(noisy, target);
  if (model.prior() == ModelConfig::KALMAN_RTS) {
    return Eigen::Vector2d(estimation::KalmanRtsStates(input.estimators(), noisy)[at].tail<2>());
  }
  if (model.prior() == ModelConfig::DETECTOR && noisy[at].velocity_mps.allFinite()) {
    return noisy[at].velocity_mps;
  }
  if (noisy.size() < 2) return Eigen::Vector2d::Constant(std::nan(""));  // refused before
  if (model.prior() != ModelConfig::LIDAR_REFIT_KALMAN) {
    return estimation::FiniteDifference(noisy, target);
  }
  // Each frame's keyframe-sweep points near its noisy box, moved into the target's ego frame.
  std::vector<estimation::TargetPoints> points(noisy.size());
  for (size_t k = 0; k < noisy.size(); ++k) {
    const DatasetFrame& f = frames[k];
    const estimation::BoxState& box = noisy[k].box;
    const double c = std::cos(f.theta_rad), sn = std::sin(f.theta_rad);
    const double cx = c * box.x - sn * box.y + f.tx_m, cy = sn * box.x + c * box.y + f.ty_m;
    // The gathering radius of estimation::TargetPointSource, so that both see the same points.
    const double radius = estimation::SearchRadius(input.lidar(), noisy[k]) + 1.0;
    const std::vector<float>& xyz = keyframes[k]->prior_xyz;
    for (size_t p = 0; p + 2 < xyz.size(); p += 3) {
      const double dx = xyz[p] - cx, dy = xyz[p + 1] - cy;
      if (dx * dx + dy * dy > radius * radius) continue;
      // p_k = R(theta) p + t, so p = R(-theta) (p_k - t).
      const double ux = xyz[p] - f.tx_m, uy = xyz[p + 1] - f.ty_m;
      points[k].xyz.emplace_back(c * ux + sn * uy, -sn * ux + c * uy, xyz[p + 2]);
      points[k].time_lag_s.push_back(0.0);
    }
  }
  return estimation::RefitKalmanEstimate(input.lidar(), input.estimators(), noisy, points, target)
      .velocity;
}

}  // namespace

void FillWindowInputs(const InputConfig& input, const ModelConfig& model,
                      const std::vector<const Keyframe*>& keyframes,
                      const std::vector<DatasetFrame>& frames, const estimation::Track& given,
                      const Normalization* normalization, bev::BevRasterizer* crop_rasterizer,
                      Sample* s, const std::vector<bool>* crop_frames, int target) {
  // The no-yaw ablation (ModelConfig.use_yaw false): the model sees no heading, neither as a
  // box feature nor as the crops' orientation (aligned with each keyframe's ego frame).
  estimation::Track yawless;
  if (!model.use_yaw()) {
    yawless = given;
    for (estimation::TrackFrame& f : yawless) f.box.yaw = 0;
  }
  const estimation::Track& noisy = model.use_yaw() ? given : yawless;
  const int t_count = static_cast<int>(frames.size());
  const int channels = bev::NumChannels(input.bev());
  const int crop_cells = input.crop().size_cells();
  // Half the crop's diagonal, plus a cell of slack: every point a crop can hold is this near.
  const double crop_half_diagonal_m =
      (0.5 * std::sqrt(2.0) * input.crop().size_cells() + 1) * input.crop().cell_size_m();
  s->noisy = given;
  s->keyframes.resize(t_count);
  const size_t crop_size = static_cast<size_t>(channels) * crop_cells * crop_cells;
  s->crops.resize(model.use_crop() ? crop_size * t_count : 0);
  for (int k = 0; k < t_count && model.use_crop(); ++k) {
    if (crop_frames != nullptr && !(*crop_frames)[k]) {
      std::fill_n(s->crops.begin() + k * crop_size, crop_size, 0.0f);
      continue;
    }
    const DatasetFrame& f = frames[k];
    // The noisy box, moved into its own keyframe's ego frame, centres the crop.
    const estimation::BoxState& box = noisy[k].box;
    const double c = std::cos(f.theta_rad), sn = std::sin(f.theta_rad);
    const double cx = c * box.x - sn * box.y + f.tx_m;
    const double cy = sn * box.x + c * box.y + f.ty_m;
    // Only the points near the crop, read where they lie: the rasterizer would drop the others
    // anyway, and the result does not depend on their order (counts, extrema, exact sums).
    thread_local std::vector<bev::PointSpan> near;
    near.clear();
    keyframes[k]->SpansNear(cx, cy, crop_half_diagonal_m, &near);
    crop_rasterizer
        ->RasterizeCrop(near, 4, cx, cy, box.yaw + f.theta_rad,
                        normalization != nullptr ? &normalization->crop() : nullptr,
                        s->crops.data() + k * crop_size)
        .IgnoreError();  // the statistics' channels are checked when they are set
  }
  for (int k = 0; k < t_count; ++k) s->keyframes[k] = frames[k].keyframe;
  s->boxes = BoxFeatures(noisy, input.estimators().min_dt_s());
  if (model.prior() == ModelConfig::DETECTOR) {
    // The model sees what it corrects: each frame's (vx, vy) is the tracker's own velocity
    // there, where it gave one.
    for (int k = 0; k < t_count; ++k) {
      if (!noisy[k].velocity_mps.allFinite()) continue;
      s->boxes[k * 10 + 8] = static_cast<float>(noisy[k].velocity_mps.x());
      s->boxes[k * 10 + 9] = static_cast<float>(noisy[k].velocity_mps.y());
    }
  }
  if (normalization != nullptr) {
    for (int k = 0; k < t_count; ++k) {
      for (int d = 0; d < 10; ++d) {
        float& v = s->boxes[k * 10 + d];
        v = static_cast<float>((v - normalization->box_mean(d)) / normalization->box_std(d));
      }
    }
  }
  s->prior = PriorOf(input, model, keyframes, frames, noisy, target);
}

void PadFrames(int num_frames, Sample* s, int num_future_frames, int target) {
  const int n = static_cast<int>(s->keyframes.size());
  s->valid_frames = n;
  s->pad_back = 0;
  if (n == 0) return;
  const int t = target < 0 ? n - 1 : target;
  const int front = (num_frames - 1 - num_future_frames) - t;
  const int back = num_future_frames - (n - 1 - t);
  if (front < 0 || back < 0 || front + back == 0) return;
  const size_t crop_size = s->crops.empty() ? 0 : s->crops.size() / n;
  // Copies of the first frame before it, of the last after it.
  const int32_t first_keyframe = s->keyframes.front(), last_keyframe = s->keyframes.back();
  const std::vector<float> first_box(s->boxes.begin(), s->boxes.begin() + 10);
  const std::vector<float> last_box(s->boxes.end() - 10, s->boxes.end());
  const std::vector<float> first_crop(s->crops.begin(), s->crops.begin() + crop_size);
  const std::vector<float> last_crop(s->crops.end() - crop_size, s->crops.end());
  s->keyframes.insert(s->keyframes.begin(), front, first_keyframe);
  s->keyframes.insert(s->keyframes.end(), back, last_keyframe);
  for (int k = 0; k < front; ++k) {
    s->boxes.insert(s->boxes.begin(), first_box.begin(), first_box.end());
    s->crops.insert(s->crops.begin(), first_crop.begin(), first_crop.end());
  }
  for (int k = 0; k < back; ++k) {
    s->boxes.insert(s->boxes.end(), last_box.begin(), last_box.end());
    s->crops.insert(s->crops.end(), last_crop.begin(), last_crop.end());
  }
  s->pad_back = back;
}

Eigen::Vector2d DecodeVelocity(const Normalization& normalization, const ModelConfig& model,
                               const float output[2], const Eigen::Vector2d& prior) {
  Eigen::Vector2d v(output[0] * normalization.target_std(0) + normalization.target_mean(0),
                    output[1] * normalization.target_std(1) + normalization.target_mean(1));
  return model.residual() ? Eigen::Vector2d(v + prior) : v;
}

Eigen::Matrix2d DecodeCovariance(const Normalization& normalization, const float output[3],
                                 double scale) {
  const double l11 = std::exp(std::clamp<double>(output[0], kMinLogScale, kMaxLogScale));
  const double l22 = std::exp(std::clamp<double>(output[1], kMinLogScale, kMaxLogScale));
  Eigen::Matrix2d lower;
  lower << l11, 0, output[2], l22;
  const Eigen::Vector2d std_mps(normalization.target_std(0), normalization.target_std(1));
  const Eigen::Matrix2d scaled = std_mps.asDiagonal() * lower;
  return scale * (scaled * scaled.transpose());
}

void WindowDataset::Fill(size_t i, const estimation::Track& noisy,
                         const Normalization* normalization, bev::BevRasterizer* crop_rasterizer,
                         Sample* s) const {
  const DatasetWindow& w = windows_[i];
  s->index = i;
  s->label = w.label;
  // The frames' keyframes, held (streamed ones stay loaded) while the sample is filled.
  std::vector<std::shared_ptr<const Keyframe>> held;
  std::vector<const Keyframe*> keyframes;
  for (const DatasetFrame& f : w.frames) {
    absl::StatusOr<std::shared_ptr<const Keyframe>> kf = GetKeyframe(f.keyframe);
    if (!kf.ok()) {
      s->status = kf.status();
      return;
    }
    keyframes.push_back(kf->get());
    held.push_back(*std::move(kf));
  }
  FillWindowInputs(input_, model_, keyframes, w.frames, noisy, normalization, crop_rasterizer, s,
                   nullptr, nuscenes::TargetFrameOf(w.window));
  const Eigen::Vector2d target = model_.residual() ? Eigen::Vector2d(w.label - s->prior) : w.label;
  s->target = {static_cast<float>(target.x()), static_cast<float>(target.y())};
}

absl::StatusOr<Normalization> WindowDataset::ComputeNormalization(
    const estimation::NoiseConfig& noise_config, int num_threads) const {
  Normalization out;
  const int threads = std::max(1, num_threads);
  // In blocks, so that streamed keyframes and the samples' crops never all sit in memory; the
  // sums run in index order whatever the thread count.
  constexpr size_t kBlock = 256;
  bev::ChannelStatsAccumulator bev_stats(channels_);
  bev::BevImage image;
  image.channels = channels_;
  image.rows = image.cols = bev_cells_;
  for (size_t begin = 0; begin < keyframes_->size(); begin += kBlock) {
    const size_t n = std::min(kBlock, keyframes_->size() - begin);
    std::vector<absl::StatusOr<std::shared_ptr<const Keyframe>>> block(n);
    ParallelFor(n, threads,
                [&](size_t j) { block[j] = GetKeyframe(static_cast<int32_t>(begin + j)); });
    for (auto& kf : block) {
      if (!kf.ok()) return kf.status();
      image.data = (*kf)->bev;
      bev_stats.Add(image);
    }
  }
  *out.mutable_bev() = bev_stats.Finish();

  const estimation::BoxNoise noise(noise_config);
  const bev::BevConfig crop_grid = this->crop_grid();
  std::vector<std::unique_ptr<bev::BevRasterizer>> rasterizers;
  for (int t = 0; t < threads; ++t)
    rasterizers.push_back(std::make_unique<bev::BevRasterizer>(crop_grid));
  bev::ChannelStatsAccumulator crop_stats(channels_);
  Moments boxes(10), targets(2);
  bev::BevImage crop;
  crop.channels = channels_;
  crop.rows = crop.cols = crop_cells_;
  const size_t crop_size = static_cast<size_t>(channels_) * crop_cells_ * crop_cells_;
  for (size_t begin = 0; begin < windows_.size(); begin += kBlock) {
    std::vector<Sample> samples(std::min(kBlock, windows_.size() - begin));
    ParallelForWorkers(samples.size(), threads, [&](size_t j, int worker) {
      const size_t i = begin + j;
      Fill(i, InputOf(i, noise), nullptr, rasterizers[worker].get(), &samples[j]);
    });
    for (const Sample& s : samples) {
      if (!s.status.ok()) return s.status;
      for (size_t k = 0; k < s.keyframes.size(); ++k) {
        boxes.Add(&s.boxes[k * 10]);
        if (model_.use_crop()) {
          crop.data.assign(s.crops.begin() + k * crop_size, s.crops.begin() + (k + 1) * crop_size);
          crop_stats.Add(crop);
        }
      }
      targets.Add(s.target.data());
    }
  }
  *out.mutable_crop() = crop_stats.Finish();
  boxes.Write(out.mutable_box_mean(), out.mutable_box_std());
  targets.Write(out.mutable_target_mean(), out.mutable_target_std());
  return out;
}

absl::Status WindowDataset::SetNormalization(const Normalization& n) {
  if (normalized_) return absl::FailedPreconditionError("SetNormalization: already normalized");
  if (n.bev().mean_size() != channels_ || n.crop().mean_size() != channels_ ||
      n.box_mean_size() != 10 || n.box_std_size() != 10 || n.target_mean_size() != 2 ||
      n.target_std_size() != 2) {
    return absl::InvalidArgumentError(absl::StrCat("Normalization: expected ", channels_,
                                                   " BEV and crop channels, 10 box features and 2 "
                                                   "targets; got ",
                                                   n.bev().mean_size(), ", ", n.crop().mean_size(),
                                                   ", ", n.box_mean_size(), " and ",
                                                   n.target_mean_size()));
  }
  bev::BevImage image;
  image.channels = channels_;
  image.rows = image.cols = bev_cells_;
  for (Keyframe& kf : *keyframes_) {
    if (streamed()) break;  // normalized as they are loaded
    image.data = std::move(kf.bev);
    absl::Status s = bev::Normalize(n.bev(), &image);
    if (!s.ok()) return s;
    kf.bev = std::move(image.data);
  }
  normalization_ = n;
  normalized_ = true;
  // Streamed keyframes loaded before now are not normalized: load them again.
  std::lock_guard<std::mutex> lock(cache_mutex_);
  cache_.clear();
  recency_.clear();
  cache_bytes_ = 0;
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<WindowDataset>> WindowDataset::Subset(
    const std::vector<size_t>& indices) const {
  // The keyframes are shared as they are: normalizing them again would change this dataset's.
  if (!normalized_) {
    return absl::FailedPreconditionError("Subset: the dataset is not normalized yet");
  }
  std::unique_ptr<WindowDataset> out(new WindowDataset(input_, model_));
  out->nusc_ = nusc_;
  out->bev_key_ = bev_key_;
  out->keyframes_ = keyframes_;
  for (size_t i : indices) {
    if (i >= windows_.size()) {
      return absl::OutOfRangeError(
          absl::StrCat("Subset: window ", i, " of a dataset of ", windows_.size()));
    }
    out->windows_.push_back(windows_[i]);
  }
  out->normalization_ = normalization_;
  out->normalized_ = true;
  return out;
}

Sample WindowDataset::MakeSample(size_t i, const estimation::BoxNoise& noise,
                                 bev::BevRasterizer* crop_rasterizer) const {
  return MakeSampleFromTrack(i, InputOf(i, noise), crop_rasterizer);
}

estimation::Track WindowDataset::InputOf(size_t i, const estimation::BoxNoise& noise) const {
  const DatasetWindow& w = windows_[i];
  return w.given_input ? *w.given_input : noise.Apply(w.truth, w.window.id());
}

Sample WindowDataset::MakeSampleFromTrack(size_t i, const estimation::Track& boxes,
                                          bev::BevRasterizer* crop_rasterizer) const {
  Sample s;
  if (boxes.size() != windows_[i].frames.size()) {
    s.status = absl::InvalidArgumentError(absl::StrCat("window ", windows_[i].window.id(), ": ",
                                                       boxes.size(), " input boxes for ",
                                                       windows_[i].frames.size(), " frames"));
    return s;
  }
  Fill(i, boxes, normalized_ ? &normalization_ : nullptr, crop_rasterizer, &s);
  if (!normalized_ || !s.status.ok()) return s;  // an incomplete sample is only its status
  PadFrames(num_frames(), &s, input_.num_future_frames(),
            nuscenes::TargetFrameOf(windows_[i].window));
  for (int d = 0; d < 2; ++d) {
    s.target[d] = static_cast<float>((s.target[d] - normalization_.target_mean(d)) /
                                     normalization_.target_std(d));
  }
  return s;
}

Eigen::Vector2d WindowDataset::Decode(const float output[2], const Sample& sample) const {
  return DecodeVelocity(normalization_, model_, output, sample.prior);
}

}  // namespace bevel::learning
