#include "bevel/refiner.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <deque>
#include <memory>
#include <optional>
#include <unordered_map>
#include <unordered_set>

#include "absl/strings/str_cat.h"
#include "base/geometry/box.h"
#include "base/geometry/rigid_transform.h"
#include "base/parallel.h"
#include "base/status_macros.h"
#include "datasets/nuscenes/labels.h"
#include "datasets/nuscenes/point_cloud.h"
#include "datasets/nuscenes/results.h"
#include "datasets/nuscenes/sweeps.h"
#include "learning/batch.h"
#include "learning/checkpoint.h"
#include "learning/learning_config.h"
#include "learning/model.h"
#include "learning/window_dataset.h"
#include "perception/bev/bev_cache.h"
#include "perception/bev/bev_rasterizer.h"

namespace bevel::refiner {
namespace {

using geometry::RigidTransform;

// How far a quaternion's norm may be from 1 (nuscenes::kUnitQuaternionTolerance).
constexpr double kUnitTolerance = 1e-3;

bool Finite(const double* v, int n) {
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(v[i])) return false;
  }
  return true;
}

absl::Status CheckPose(const Pose& pose, const std::string& what) {
  if (!Finite(pose.translation_m.data(), 3)) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": translation_m is not finite"));
  }
  if (!Finite(pose.rotation_wxyz.data(), 4)) {
    return absl::InvalidArgumentError(absl::StrCat(what, ": rotation_wxyz is not finite"));
  }
  double norm = 0;
  for (double q : pose.rotation_wxyz) norm += q * q;
  norm = std::sqrt(norm);
  if (std::abs(norm - 1.0) > kUnitTolerance) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, ": rotation_wxyz has norm ", norm, ", not a unit quaternion"));
  }
  return absl::OkStatus();
}

absl::Status CheckTrack(const Track& t, size_t index) {
  const std::string where = absl::StrCat("track ", index, " (id '", t.track_id, "')");
  if (t.track_id.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("track ", index, ": track_id is empty"));
  }
  if (!Finite(t.box.center_m.data(), 3)) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": box.center_m is not finite"));
  }
  for (double s : t.box.size_wlh_m) {
    if (!(s > 0) || !std::isfinite(s)) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": box.size_wlh_m must be finite and > 0"));
    }
  }
  Pose rotation;
  rotation.rotation_wxyz = t.box.rotation_wxyz;
  BEVEL_RETURN_IF_ERROR(CheckPose(rotation, absl::StrCat(where, ": box")));
  if (t.velocity_mps && !Finite(t.velocity_mps->data(), 2)) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": velocity_mps is not finite"));
  }
  if (!std::isfinite(t.score)) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": score is not finite"));
  }
  return absl::OkStatus();
}

nuscenes::EgoPose EgoPoseOf(const Pose& p) {
  nuscenes::EgoPose out;
  out.translation = p.translation_m;
  out.rotation = p.rotation_wxyz;
  return out;
}

struct Sweep {
  nuscenes::PointCloud points;  // LiDAR frame
  Pose T_global_from_ego;
  RigidTransform global_from_ego;
  int64_t timestamp_us = 0;
};

struct KeyframeState {
  int64_t timestamp_us = 0;
  Pose T_global_from_ego;
  RigidTransform global_from_ego;
  // Crop points and the LiDAR prior's points (no BEV: only its embedding is kept).
  std::shared_ptr<const learning::Keyframe> points;
  torch::Tensor bev_embedding;  // bev_embed_dim, or undefined without a BEV branch
  // Without shared keyframes: the sweeps it stacks, newest first, to rebuild it per window.
  std::vector<std::shared_ptr<const Sweep>> sweeps;
};

// One track's boxes at consecutive keyframes, oldest first (at most T).
struct History {
  std::deque<Box> boxes;
  // The tracker's velocity with each box (global, m/s), NaN where it gave none: the DETECTOR
  // prior's input.
  std::deque<std::array<double, 2>> velocities;
  // Each box's crop embedding (crop_embed_dim), once a window has encoded it; undefined
  // before (Options::reuse_crop_embeddings).
  std::deque<torch::Tensor> crop_embeddings;
  int64_t last_timestamp_us = 0;
};

// A refined window's frames in its track's history: frame k is history->boxes[first + k];
// rasterize[k] when its crop embedding is not held yet.
struct CropSlots {
  History* history = nullptr;
  int first = 0;
  std::vector<bool> rasterize;
};

}  // namespace

const char* OutcomeName(Outcome outcome) {
  switch (outcome) {
    case Outcome::kRefined:
      return "refined";
    case Outcome::kShortHistory:
      return "short_history";
    case Outcome::kKeyframeGap:
      return "keyframe_gap";
    case Outcome::kOutOfRange:
      return "out_of_range";
    case Outcome::kNonFinite:
      return "non_finite";
  }
  return "unknown";
}

const char* VelocitySourceName(VelocitySource source) {
  switch (source) {
    case VelocitySource::kModel:
      return "model";
    case VelocitySource::kTracker:
      return "tracker";
    case VelocitySource::kFiniteDifference:
      return "finite_difference";
    case VelocitySource::kNone:
      return "none";
  }
  return "unknown";
}

namespace {

// The classes a checkpoint was trained on, each a devkit detection class and listed once;
// "car" when none is recorded (CheckpointMeta.detection_names).
absl::StatusOr<std::vector<std::string>> TrainedClasses(const std::string& path,
                                                        const learning::CheckpointMeta& meta) {
  if (meta.detection_names().empty()) return std::vector<std::string>{"car"};
  const std::vector<std::string>& known = nuscenes::DetectionClasses();
  std::vector<std::string> out;
  for (int i = 0; i < meta.detection_names_size(); ++i) {
    const std::string& name = meta.detection_names(i);
    if (std::find(known.begin(), known.end(), name) == known.end() ||
        std::find(out.begin(), out.end(), name) != out.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(path, ": CheckpointMeta.detection_names[", i, "]: '", name,
                       "' is not a detection class, or is listed twice"));
    }
    out.push_back(name);
  }
  return out;
}

}  // namespace

struct Refiner::Impl {
  Options options;
  learning::CheckpointMeta meta;
  learning::TemporalVelocityPredictor model{nullptr};
  RigidTransform ego_from_lidar;
  std::vector<std::string> classes;
  int num_frames = 0, min_frames = 0, channels = 0, crop_cells = 0, bev_cells = 0, max_sweeps = 0;
  double half_extent_m = 0;

  std::deque<std::shared_ptr<const Sweep>> sweeps;  // newest last
  std::deque<KeyframeState> keyframes;              // newest last, at most T
  std::unordered_map<std::string, History> tracks;

  // Accumulates `n` sweeps ending at sweeps[newest] (newest first, as the devkit follows prev
  // links) into the newest one's ego frame, as nuscenes::AccumulateSweeps does.
  nuscenes::PointCloud Accumulate(const std::vector<std::shared_ptr<const Sweep>>& newest_first,
                                  int n) const {
    const Sweep& ref = *newest_first.front();
    const Eigen::Matrix4d car_from_global = ref.global_from_ego.inverse().ToMatrix();
    const Eigen::Matrix4d car_from_current = ego_from_lidar.ToMatrix();
    const double ref_time_s = 1e-6 * static_cast<double>(ref.timestamp_us);
    std::vector<const nuscenes::PointCloud*> clouds;
    std::vector<Eigen::Matrix4d> transforms;
    std::vector<double> lags;
    for (int k = 0; k < n && k < static_cast<int>(newest_first.size()); ++k) {
      const Sweep& s = *newest_first[k];
      clouds.push_back(&s.points);
      transforms.push_back(nuscenes::RefEgoFromSweep(car_from_global, s.global_from_ego.ToMatrix(),
                                                     car_from_current));
      lags.push_back(ref_time_s - 1e-6 * static_cast<double>(s.timestamp_us));
    }
    nuscenes::PointCloud out;
    nuscenes::AccumulateLoaded(clouds, transforms, lags, options.min_distance_m, &out);
    return out;
  }

  // A full BEV's rasterizer and image, kept from keyframe to keyframe: a fresh 22 MB image
  // (paper grid) a keyframe cost more in page faults than rasterizing it.
  struct BevScratch {
    std::unique_ptr<bev::BevRasterizer> rasterizer;
    bev::BevImage image;
  };
  BevScratch bev_scratch;  // the shared keyframes'; a per-window rebuild brings its own

  // The keyframe's crop points and (with a BEV branch) its normalized BEV's embedding.
  absl::Status BuildKeyframe(const std::vector<std::shared_ptr<const Sweep>>& newest_first,
                             KeyframeState* kf, BevScratch* scratch) {
    const learning::InputConfig& input = meta.input();
    auto points = std::make_shared<learning::Keyframe>();
    learning::SetKeyframePoints(meta.model(), input,
                                Accumulate(newest_first, input.crop().nsweeps()), points.get());
    kf->points = std::move(points);
    if (!meta.model().use_bev()) return absl::OkStatus();
    const nuscenes::PointCloud cloud = Accumulate(newest_first, input.bev().nsweeps());
    if (!scratch->rasterizer)
      scratch->rasterizer = std::make_unique<bev::BevRasterizer>(input.bev());
    bev::BevImage& image = scratch->image;
    scratch->rasterizer->Rasterize(cloud.xyzi.data(), cloud.size(), nuscenes::PointCloud::kStride,
                                   &image);
    // The model trained on BEVs read back from its half-precision cache: the same rounding.
    if (!input.bev_cache_dir().empty()) bev::RoundTripSparseHalf(&image);
    BEVEL_RETURN_IF_ERROR(bev::Normalize(meta.normalization().bev(), &image));
    torch::NoGradGuard no_grad;
    const torch::Tensor bev =
        torch::from_blob(image.data.data(), {1, channels, bev_cells, bev_cells}, torch::kFloat32);
    kf->bev_embedding = model->EncodeBev(bev).reshape({-1}).contiguous();
    return absl::OkStatus();
  }

  // B x T x crop_embed_dim for a batch of samples (padded to t_count frames at the front, as
  // PadFrames does): the held embeddings, and the rasterized crops encoded in one call and
  // kept in their tracks' histories.
  torch::Tensor CropEmbeddings(const std::vector<learning::Sample>& samples, CropSlots* slots,
                               int t_count, int64_t crop_size) {
    const int64_t batch = static_cast<int64_t>(samples.size());
    std::vector<std::pair<int64_t, int>> fresh;  // (sample, frame) of each crop to encode
    for (int64_t b = 0; b < batch; ++b) {
      for (size_t k = 0; k < slots[b].rasterize.size(); ++k) {
        if (slots[b].rasterize[k]) fresh.emplace_back(b, static_cast<int>(k));
      }
    }
    if (!fresh.empty()) {
      torch::Tensor crops = torch::empty(
          {static_cast<int64_t>(fresh.size()), channels, crop_cells, crop_cells}, torch::kFloat32);
      float* dst = crops.data_ptr<float>();
      for (size_t f = 0; f < fresh.size(); ++f) {
        const auto [b, k] = fresh[f];
        const int pad = t_count - static_cast<int>(slots[b].rasterize.size());
        std::memcpy(dst + f * crop_size, samples[b].crops.data() + (pad + k) * crop_size,
                    crop_size * sizeof(float));
      }
      const torch::Tensor encoded = model->EncodeCrops(crops);
      for (size_t f = 0; f < fresh.size(); ++f) {
        const auto [b, k] = fresh[f];
        slots[b].history->crop_embeddings[slots[b].first + k] = encoded[f].clone();
      }
    }
    const int64_t embed = meta.model().crop_embed_dim();
    torch::Tensor out = torch::empty({batch, t_count, embed}, torch::kFloat32);
    float* dst = out.data_ptr<float>();
    for (int64_t b = 0; b < batch; ++b) {
      const int n = static_cast<int>(slots[b].rasterize.size());
      for (int k = 0; k < t_count; ++k) {
        // A padding frame repeats the first frame (PadFrames); the model masks it anyway.
        const int frame = std::max(0, k - (t_count - n));
        const torch::Tensor& e = slots[b].history->crop_embeddings[slots[b].first + frame];
        std::memcpy(dst + (b * t_count + k) * embed, e.data_ptr<float>(), embed * sizeof(float));
      }
    }
    return out;
  }

  // Refine's stages (defined below it): the call's checks; the keyframe (returns the previous
  // one's timestamp, -1 when none); the tracks' histories; the keyframe gaps; a track's
  // fallback result, then its window (nullopt, with the outcome set, when it cannot be
  // refined); and the batched inference.
  absl::Status CheckRefine(const std::string& where, int64_t keyframe_timestamp_us,
                           const std::vector<Track>& given) const;
  absl::StatusOr<int64_t> PushKeyframe(int64_t keyframe_timestamp_us);
  void UpdateHistories(const std::vector<Track>& given, int64_t previous_us,
                       int64_t keyframe_timestamp_us);
  std::vector<bool> GapsWithin() const;
  void SetFallback(const Track& t, const History& h, Result* r) const;
  std::optional<estimation::Track> WindowOf(const Track& t, const std::vector<bool>& gap_within,
                                            Result* r) const;
  // What every batch of one Refine call shares.
  struct BatchContext {
    std::vector<std::vector<learning::DatasetFrame>> frames_of_length;  // by window length
    std::vector<std::unique_ptr<bev::BevRasterizer>> rasterizers;       // crops', one a worker
    std::vector<BevScratch> rebuild_scratch;  // without shared keyframes, one a worker
    std::vector<CropSlots> crop_slots;        // a refined window each, with reuse_crops
    bool reuse_crops = false;
    int64_t crop_size = 0;  // floats in one frame's crop
  };
  BatchContext MakeBatchContext(const std::vector<Track>& given, const std::vector<size_t>& refine,
                                const std::vector<estimation::Track>& windows);
  struct Batch {
    std::vector<learning::Sample> samples;
    std::vector<std::vector<KeyframeState>> rebuilt;  // without shared keyframes
  };
  absl::StatusOr<Batch> BuildBatch(const std::vector<estimation::Track>& windows, size_t begin,
                                   size_t n, BatchContext* ctx);
  torch::Tensor ForwardBatch(const Batch& batch, size_t begin, BatchContext* ctx);
  void StoreBatch(const torch::Tensor& y, const Batch& batch, const std::vector<size_t>& refine,
                  size_t begin, std::vector<Result>* results) const;

  size_t SweepBytes() const {
    size_t n = 0;
    std::unordered_set<const Sweep*> seen;
    auto add = [&](const std::shared_ptr<const Sweep>& s) {
      if (seen.insert(s.get()).second) n += s->points.xyzi.size() * sizeof(float) + sizeof(Sweep);
    };
    for (const auto& s : sweeps) add(s);
    for (const KeyframeState& kf : keyframes) {
      for (const auto& s : kf.sweeps) add(s);
    }
    return n;
  }
};

Refiner::Refiner(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Refiner::~Refiner() = default;

absl::StatusOr<std::unique_ptr<Refiner>> Refiner::Create(const std::string& checkpoint_path,
                                                         const Options& options) {
  if (options.num_threads < 1 || options.num_threads > 256) {
    return absl::InvalidArgumentError(
        absl::StrCat("Options.num_threads = ", options.num_threads, "; it must be in [1, 256]"));
  }
  if (options.batch_size < 1 || options.batch_size > 4096) {
    return absl::InvalidArgumentError(
        absl::StrCat("Options.batch_size = ", options.batch_size, "; it must be in [1, 4096]"));
  }
  if (!(options.max_keyframe_gap_s > 0) || !std::isfinite(options.max_keyframe_gap_s)) {
    return absl::InvalidArgumentError("Options.max_keyframe_gap_s must be finite and > 0");
  }
  if (!(options.min_distance_m >= 0) || !std::isfinite(options.min_distance_m)) {
    return absl::InvalidArgumentError("Options.min_distance_m must be finite and >= 0");
  }
  if (options.max_points_per_sweep < 1 || options.max_points_per_sweep > (int64_t{1} << 26)) {
    return absl::InvalidArgumentError(
        absl::StrCat("Options.max_points_per_sweep = ", options.max_points_per_sweep,
                     "; it must be in [1, 2^26]"));
  }
  if (options.max_tracks < 1 || options.max_tracks > 100000) {
    return absl::InvalidArgumentError(
        absl::StrCat("Options.max_tracks = ", options.max_tracks, "; it must be in [1, 100000]"));
  }
  BEVEL_RETURN_IF_ERROR(CheckPose(options.T_ego_from_lidar, "Options.T_ego_from_lidar"));
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  BEVEL_ASSIGN_OR_RETURN(impl->model, learning::LoadCheckpoint(checkpoint_path, &impl->meta));
  impl->model->SetTraining(false);
  if (options.set_torch_threads) torch::set_num_threads(options.num_threads);
  const learning::InputConfig& input = impl->meta.input();
  impl->ego_from_lidar = RigidTransform::FromNuScenes(options.T_ego_from_lidar.translation_m,
                                                      options.T_ego_from_lidar.rotation_wxyz);
  if (input.num_future_frames() > 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(checkpoint_path, ": an offline model (", input.num_future_frames(),
                     " keyframes after its target); the online refiner needs a causal one"));
  }
  impl->num_frames = input.num_frames();
  impl->min_frames = learning::MinFrames(input);
  impl->channels = bev::NumChannels(input.bev());
  impl->crop_cells = input.crop().size_cells();
  impl->bev_cells = bev::BevCells(input.bev());
  impl->half_extent_m = 0.5 * input.bev().extent_m();
  impl->max_sweeps = std::max(input.bev().nsweeps(), input.crop().nsweeps());
  if (!impl->meta.has_normalization() || impl->meta.normalization().box_mean_size() != 10) {
    return absl::InvalidArgumentError(
        absl::StrCat(checkpoint_path, ": the checkpoint has no normalization (not trained?)"));
  }
  BEVEL_ASSIGN_OR_RETURN(impl->classes, TrainedClasses(checkpoint_path, impl->meta));
  return std::unique_ptr<Refiner>(new Refiner(std::move(impl)));
}

absl::Status Refiner::Reset(const Pose& T_ego_from_lidar) {
  BEVEL_RETURN_IF_ERROR(CheckPose(T_ego_from_lidar, "Reset: T_ego_from_lidar"));
  Reset();
  impl_->options.T_ego_from_lidar = T_ego_from_lidar;
  impl_->ego_from_lidar =
      RigidTransform::FromNuScenes(T_ego_from_lidar.translation_m, T_ego_from_lidar.rotation_wxyz);
  return absl::OkStatus();
}

int Refiner::num_frames() const { return impl_->num_frames; }
int Refiner::min_frames() const { return impl_->min_frames; }
int Refiner::nsweeps() const { return impl_->max_sweeps; }
const std::vector<std::string>& Refiner::classes() const { return impl_->classes; }

void Refiner::Reset() {
  impl_->sweeps.clear();
  impl_->keyframes.clear();
  impl_->tracks.clear();
}

MemoryUse Refiner::BytesHeld() const {
  MemoryUse m;
  m.sweep_bytes = impl_->SweepBytes();
  for (const KeyframeState& kf : impl_->keyframes) {
    const learning::Keyframe& p = *kf.points;
    m.keyframe_bytes += (p.crop_points.size() + p.prior_xyz.size() + p.tile_begin.size()) * 4 +
                        (kf.bev_embedding.defined() ? kf.bev_embedding.numel() * 4 : 0) +
                        sizeof(KeyframeState);
  }
  for (const auto& [id, h] : impl_->tracks) {
    m.track_bytes += id.size() + sizeof(History) + h.boxes.size() * sizeof(Box);
    for (const torch::Tensor& e : h.crop_embeddings) {
      if (e.defined()) m.track_bytes += e.numel() * sizeof(float);
    }
  }
  return m;
}

absl::Status Refiner::AddSweep(const float* points_xyzi, size_t num_points,
                               const Pose& T_global_from_ego, int64_t timestamp_us) {
  Impl& im = *impl_;
  const std::string where = absl::StrCat("AddSweep(timestamp_us ", timestamp_us, ")");
  if (num_points > static_cast<size_t>(im.options.max_points_per_sweep)) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": ", num_points,
                                                   " points; Options.max_points_per_sweep is ",
                                                   im.options.max_points_per_sweep));
  }
  if (num_points > 0 && points_xyzi == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": points_xyzi is null"));
  }
  if (!im.sweeps.empty() && timestamp_us <= im.sweeps.back()->timestamp_us) {
    return absl::InvalidArgumentError(absl::StrCat(where, ": not after the previous sweep's ",
                                                   im.sweeps.back()->timestamp_us,
                                                   " (call Reset() to start a new sequence)"));
  }
  BEVEL_RETURN_IF_ERROR(CheckPose(T_global_from_ego, absl::StrCat(where, ": T_global_from_ego")));
  static constexpr const char* kFields[] = {"x", "y", "z", "intensity"};
  for (size_t i = 0; i < 4 * num_points; ++i) {
    if (!std::isfinite(points_xyzi[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": point ", i / 4, " field ", kFields[i % 4], " is not finite"));
    }
  }
  auto sweep = std::make_shared<Sweep>();
  sweep->points.xyzi.assign(points_xyzi, points_xyzi + 4 * num_points);
  sweep->T_global_from_ego = T_global_from_ego;
  sweep->global_from_ego = RigidTransform::FromNuScenes(T_global_from_ego.translation_m,
                                                        T_global_from_ego.rotation_wxyz);
  sweep->timestamp_us = timestamp_us;
  im.sweeps.push_back(std::move(sweep));
  while (static_cast<int>(im.sweeps.size()) > im.max_sweeps) im.sweeps.pop_front();
  return absl::OkStatus();
}

// Refine's stages, in the order it runs them.

absl::Status Refiner::Impl::CheckRefine(const std::string& where, int64_t keyframe_timestamp_us,
                                        const std::vector<Track>& given) const {
  if (sweeps.empty() || sweeps.back()->timestamp_us != keyframe_timestamp_us) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": the latest sweep is not at this timestamp (",
                     sweeps.empty() ? "no sweep yet" : absl::StrCat(sweeps.back()->timestamp_us),
                     "); AddSweep the keyframe's sweep first"));
  }
  if (!keyframes.empty() && keyframe_timestamp_us <= keyframes.back().timestamp_us) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": not after the previous keyframe's ", keyframes.back().timestamp_us));
  }
  if (given.size() > static_cast<size_t>(options.max_tracks)) {
    return absl::InvalidArgumentError(absl::StrCat(
        where, ": ", given.size(), " tracks; Options.max_tracks is ", options.max_tracks));
  }
  std::unordered_set<std::string> ids;
  for (size_t i = 0; i < given.size(); ++i) {
    if (absl::Status s = CheckTrack(given[i], i); !s.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": ", s.message()));
    }
    if (!ids.insert(given[i].track_id).second) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": track ", i, ": track_id '", given[i].track_id, "' is repeated"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<int64_t> Refiner::Impl::PushKeyframe(int64_t keyframe_timestamp_us) {
  // Built once, shared by every track's window now and later.
  KeyframeState kf;
  kf.timestamp_us = keyframe_timestamp_us;
  kf.T_global_from_ego = sweeps.back()->T_global_from_ego;
  kf.global_from_ego = sweeps.back()->global_from_ego;
  const std::vector<std::shared_ptr<const Sweep>> newest_first(sweeps.rbegin(), sweeps.rend());
  if (options.share_keyframes) {
    BEVEL_RETURN_IF_ERROR(BuildKeyframe(newest_first, &kf, &bev_scratch));
  } else {
    kf.sweeps = newest_first;
    kf.points = std::make_shared<learning::Keyframe>();
  }
  const int64_t previous_us = keyframes.empty() ? -1 : keyframes.back().timestamp_us;
  keyframes.push_back(std::move(kf));
  while (static_cast<int>(keyframes.size()) > num_frames) keyframes.pop_front();
  return previous_us;
}

void Refiner::Impl::UpdateHistories(const std::vector<Track>& given, int64_t previous_us,
                                    int64_t keyframe_timestamp_us) {
  // A track continues when it was given at the previous keyframe; the others go.
  std::unordered_map<std::string, History> next_tracks;
  for (const Track& t : given) {
    History h;
    auto it = tracks.find(t.track_id);
    if (it != tracks.end() && it->second.last_timestamp_us == previous_us) {
      h = std::move(it->second);
    }
    h.boxes.push_back(t.box);
    h.velocities.push_back(
        t.velocity_mps.value_or(std::array<double, 2>{std::nan(""), std::nan("")}));
    h.crop_embeddings.emplace_back();
    while (static_cast<int>(h.boxes.size()) > num_frames) {
      h.boxes.pop_front();
      h.velocities.pop_front();
      h.crop_embeddings.pop_front();
    }
    h.last_timestamp_us = keyframe_timestamp_us;
    next_tracks.emplace(t.track_id, std::move(h));
  }
  tracks = std::move(next_tracks);
}

std::vector<bool> Refiner::Impl::GapsWithin() const {
  // gap_within[n]: a keyframe gap among the last n keyframes (a gap before the oldest of a
  // window's keyframes does not matter).
  const int kept = static_cast<int>(keyframes.size());
  std::vector<bool> gap_within(kept + 1, false);
  for (int n = 2; n <= kept; ++n) {
    const KeyframeState& a = keyframes[kept - n];
    const KeyframeState& b = keyframes[kept - n + 1];
    gap_within[n] =
        gap_within[n - 1] ||
        1e-6 * static_cast<double>(b.timestamp_us - a.timestamp_us) > options.max_keyframe_gap_s;
  }
  return gap_within;
}

void Refiner::Impl::SetFallback(const Track& t, const History& h, Result* r) const {
  r->track_id = t.track_id;
  r->history_frames = static_cast<int>(h.boxes.size());
  if (t.velocity_mps) {
    r->source = VelocitySource::kTracker;
    r->velocity_mps = *t.velocity_mps;
    r->has_velocity = true;
  } else if (h.boxes.size() >= 2) {
    const Box& a = h.boxes[h.boxes.size() - 2];
    const Box& b = h.boxes.back();
    const double dt = 1e-6 * static_cast<double>(keyframes.back().timestamp_us -
                                                 keyframes[keyframes.size() - 2].timestamp_us);
    r->source = VelocitySource::kFiniteDifference;
    r->velocity_mps = {(b.center_m[0] - a.center_m[0]) / dt, (b.center_m[1] - a.center_m[1]) / dt};
    r->has_velocity = true;
  } else {
    r->source = VelocitySource::kNone;
    r->velocity_mps = {std::nan(""), std::nan("")};
    r->has_velocity = false;
  }
}

std::optional<estimation::Track> Refiner::Impl::WindowOf(const Track& t,
                                                         const std::vector<bool>& gap_within,
                                                         Result* r) const {
  const History& h = tracks.at(t.track_id);
  const KeyframeState& final_kf = keyframes.back();
  const nuscenes::EgoPose final_ego = EgoPoseOf(final_kf.T_global_from_ego);
  const geometry::Box3d final_box =
      nuscenes::BoxToEgo(geometry::Box3d{Eigen::Vector3d(t.box.center_m.data()), t.box.size_wlh_m,
                                         t.box.rotation_wxyz},
                         final_ego);
  if (r->history_frames < min_frames) {
    r->outcome = Outcome::kShortHistory;
    r->reason = absl::StrCat("seen at ", r->history_frames,
                             " consecutive keyframes; the model needs ", min_frames);
    return std::nullopt;
  }
  if (r->history_frames == 1 && !t.velocity_mps) {
    r->outcome = Outcome::kShortHistory;
    r->reason = "seen at 1 keyframe with no tracker velocity; the model needs one of the two";
    return std::nullopt;
  }
  const int frames_used = std::min(r->history_frames, num_frames);
  if (gap_within[frames_used]) {
    r->outcome = Outcome::kKeyframeGap;
    r->reason = absl::StrCat("the window's keyframes are more than ", options.max_keyframe_gap_s,
                             " s apart");
    return std::nullopt;
  }
  if (std::abs(final_box.center_m.x()) > half_extent_m ||
      std::abs(final_box.center_m.y()) > half_extent_m) {
    r->outcome = Outcome::kOutOfRange;
    r->reason =
        absl::StrCat("the box is outside the model's BEV grid (", half_extent_m, " m each way)");
    return std::nullopt;
  }
  // The boxes in the final ego frame.
  const Eigen::Vector3d final_origin(final_kf.T_global_from_ego.translation_m.data());
  const int kept = static_cast<int>(keyframes.size());
  estimation::Track window;
  const int first_box = static_cast<int>(h.boxes.size()) - frames_used;
  for (int j = 0; j < frames_used; ++j) {
    const KeyframeState& kk = keyframes[kept - frames_used + j];
    const Box& b = h.boxes[first_box + j];
    const geometry::Box3d box = nuscenes::BoxToEgo(
        geometry::Box3d{Eigen::Vector3d(b.center_m.data()), b.size_wlh_m, b.rotation_wxyz},
        final_ego);
    estimation::TrackFrame f;
    f.timestamp_us = kk.timestamp_us;
    const Eigen::Vector3d origin(kk.T_global_from_ego.translation_m.data());
    f.ego_xy = nuscenes::VectorToEgo(origin - final_origin, final_ego).head<2>();
    f.box = {box.center_m.x(),  box.center_m.y(),  box.center_m.z(), box.size_wlh_m[1],
             box.size_wlh_m[0], box.size_wlh_m[2], box.yaw_rad()};
    const std::array<double, 2>& v = h.velocities[first_box + j];
    f.velocity_mps = nuscenes::VectorToEgo(Eigen::Vector3d(v[0], v[1], 0.0), final_ego).head<2>();
    window.push_back(f);
  }
  return window;
}

Refiner::Impl::BatchContext Refiner::Impl::MakeBatchContext(
    const std::vector<Track>& given, const std::vector<size_t>& refine,
    const std::vector<estimation::Track>& windows) {
  const learning::InputConfig& input = meta.input();
  const learning::ModelConfig& model_config = meta.model();
  BatchContext ctx;
  // The frames' transforms from the final ego frame of the windows of each length, shared by
  // every window now; a frame's keyframe is its index into keyframes.
  const int kept = static_cast<int>(keyframes.size());
  ctx.frames_of_length.resize(kept + 1);
  for (int n = std::min(min_frames, kept); n <= kept; ++n) {
    std::vector<RigidTransform> poses;
    ctx.frames_of_length[n].resize(n);
    for (int j = 0; j < n; ++j) {
      ctx.frames_of_length[n][j].keyframe = kept - n + j;
      poses.push_back(keyframes[kept - n + j].global_from_ego);
    }
    learning::SetFrameTransforms(poses, &ctx.frames_of_length[n]);
  }
  const bev::BevConfig crop_grid = bev::CropGridConfig(input.bev(), input.crop());
  for (int w = 0; w < options.num_threads; ++w) {
    ctx.rasterizers.push_back(std::make_unique<bev::BevRasterizer>(crop_grid));
  }
  ctx.rebuild_scratch.resize(options.share_keyframes ? 0 : options.num_threads);
  ctx.crop_size = static_cast<int64_t>(channels) * crop_cells * crop_cells;
  // With kept crop embeddings, a window rasterizes and encodes only the crops of the frames
  // whose embedding its track does not hold yet: at most one a track per keyframe.
  ctx.reuse_crops =
      model_config.use_crop() && options.share_keyframes && options.reuse_crop_embeddings;
  ctx.crop_slots.resize(refine.size());
  if (!ctx.reuse_crops) return ctx;
  for (size_t i = 0; i < refine.size(); ++i) {
    History& h = tracks.at(given[refine[i]].track_id);
    CropSlots& slots = ctx.crop_slots[i];
    const int frames_used = static_cast<int>(windows[i].size());
    slots.first = static_cast<int>(h.boxes.size()) - frames_used;
    slots.history = &h;
    slots.rasterize.resize(frames_used);
    for (int k = 0; k < frames_used; ++k) {
      slots.rasterize[k] = !h.crop_embeddings[slots.first + k].defined();
    }
  }
  return ctx;
}

absl::StatusOr<Refiner::Impl::Batch> Refiner::Impl::BuildBatch(
    const std::vector<estimation::Track>& windows, size_t begin, size_t n, BatchContext* ctx) {
  const learning::InputConfig& input = meta.input();
  const int kept = static_cast<int>(keyframes.size());
  Batch batch;
  batch.samples.resize(n);
  // Without shared keyframes, every window's keyframes are built again for it.
  batch.rebuilt.resize(options.share_keyframes ? 0 : n);
  std::vector<absl::Status> status(n);
  ParallelForWorkers(n, options.num_threads, [&](size_t j, int worker) {
    const std::vector<learning::DatasetFrame>& frames =
        ctx->frames_of_length[windows[begin + j].size()];
    std::vector<const learning::Keyframe*> points;
    if (!options.share_keyframes) batch.rebuilt[j].resize(kept);
    for (const learning::DatasetFrame& f : frames) {
      if (options.share_keyframes) {
        points.push_back(keyframes[f.keyframe].points.get());
        continue;
      }
      status[j] = BuildKeyframe(keyframes[f.keyframe].sweeps, &batch.rebuilt[j][f.keyframe],
                                &ctx->rebuild_scratch[worker]);
      if (!status[j].ok()) return;
      points.push_back(batch.rebuilt[j][f.keyframe].points.get());
    }
    learning::FillWindowInputs(input, meta.model(), points, frames, windows[begin + j],
                               &meta.normalization(), ctx->rasterizers[worker].get(),
                               &batch.samples[j],
                               ctx->reuse_crops ? &ctx->crop_slots[begin + j].rasterize : nullptr);
    learning::PadFrames(num_frames, &batch.samples[j]);
  });
  for (const absl::Status& s : status) BEVEL_RETURN_IF_ERROR(s);
  return batch;
}

torch::Tensor Refiner::Impl::ForwardBatch(const Batch& batch, size_t begin, BatchContext* ctx) {
  const learning::ModelConfig& model_config = meta.model();
  const std::vector<learning::Sample>& samples = batch.samples;
  const int64_t n = static_cast<int64_t>(samples.size());
  const int t_count = num_frames;
  learning::ModelInputs inputs;
  torch::Tensor bev_embeddings;
  if (model_config.use_bev()) {
    const int64_t embed = model_config.bev_embed_dim();
    bev_embeddings = torch::empty({n, t_count, embed}, torch::kFloat32);
    float* dst = bev_embeddings.data_ptr<float>();
    for (int64_t b = 0; b < n; ++b) {
      for (int k = 0; k < t_count; ++k) {
        const int32_t kf = samples[b].keyframes[k];
        const torch::Tensor& e = options.share_keyframes ? keyframes[kf].bev_embedding
                                                         : batch.rebuilt[b][kf].bev_embedding;
        std::memcpy(dst + (b * t_count + k) * embed, e.data_ptr<float>(), embed * sizeof(float));
      }
    }
  }
  const int64_t crop_size = ctx->crop_size;
  if (model_config.use_crop() && !ctx->reuse_crops) {
    inputs.crops = torch::empty({n, t_count, channels, crop_cells, crop_cells}, torch::kFloat32);
    float* dst = inputs.crops.data_ptr<float>();
    for (int64_t b = 0; b < n; ++b) {
      std::memcpy(dst + b * t_count * crop_size, samples[b].crops.data(),
                  t_count * crop_size * sizeof(float));
    }
  }
  inputs.boxes = torch::empty({n, t_count, learning::kBoxFeatures}, torch::kFloat32);
  float* boxes = inputs.boxes.data_ptr<float>();
  for (int64_t b = 0; b < n; ++b) {
    std::memcpy(boxes + b * t_count * learning::kBoxFeatures, samples[b].boxes.data(),
                t_count * learning::kBoxFeatures * sizeof(float));
  }
  inputs.padding = learning::PaddingMask(samples, t_count);
  return (ctx->reuse_crops
              ? model->ForwardFromEmbeddings(
                    bev_embeddings,
                    CropEmbeddings(samples, &ctx->crop_slots[begin], t_count, crop_size), inputs)
              : model->ForwardFromBevEmbeddings(bev_embeddings, inputs))
      .contiguous();
}

void Refiner::Impl::StoreBatch(const torch::Tensor& y, const Batch& batch,
                               const std::vector<size_t>& refine, size_t begin,
                               std::vector<Result>* results) const {
  const float* values = y.data_ptr<float>();
  const Eigen::Matrix3d& R = keyframes.back().global_from_ego.rotation();
  const int width = learning::OutputWidth(meta.model());
  for (size_t j = 0; j < batch.samples.size(); ++j) {
    const learning::Sample& sample = batch.samples[j];
    Result& r = (*results)[refine[begin + j]];
    const float* out = values + width * j;
    const Eigen::Vector2d v_ego =
        learning::DecodeVelocity(meta.normalization(), meta.model(), out, sample.prior);
    std::optional<Eigen::Matrix2d> covariance;
    if (meta.model().uncertainty()) {
      // The planar rotation only: the ego's roll and pitch are near 0 and leave z out.
      const Eigen::Matrix2d R2 = R.topLeftCorner<2, 2>();
      covariance =
          R2 * learning::DecodeCovariance(meta.normalization(), out + 2, meta.covariance_scale()) *
          R2.transpose();
      if (!covariance->allFinite()) {
        r.outcome = Outcome::kNonFinite;
        r.reason = "the model gave a non-finite covariance";
        continue;
      }
    }
    const Eigen::Vector3d v = R * Eigen::Vector3d(v_ego.x(), v_ego.y(), 0.0);
    const Eigen::Vector3d p = R * Eigen::Vector3d(sample.prior.x(), sample.prior.y(), 0.0);
    if (!v.allFinite() || !p.allFinite()) {
      r.outcome = Outcome::kNonFinite;
      r.reason = "the model or its prior gave a non-finite velocity";
      continue;
    }
    r.outcome = Outcome::kRefined;
    r.source = VelocitySource::kModel;
    r.has_velocity = true;
    r.velocity_mps = {v.x(), v.y()};
    r.prior_mps = std::array<double, 2>{p.x(), p.y()};
    r.velocity_covariance_mps2.reset();
    r.velocity_dof = meta.velocity_dof();
    if (covariance.has_value()) {
      r.velocity_covariance_mps2 =
          std::array<double, 3>{(*covariance)(0, 0), (*covariance)(0, 1), (*covariance)(1, 1)};
    }
    r.reason.clear();
  }
}

absl::StatusOr<std::vector<Result>> Refiner::Refine(int64_t keyframe_timestamp_us,
                                                    const std::vector<Track>& tracks) {
  Impl& im = *impl_;
  const std::string where = absl::StrCat("Refine(timestamp_us ", keyframe_timestamp_us, ")");
  BEVEL_RETURN_IF_ERROR(im.CheckRefine(where, keyframe_timestamp_us, tracks));
  BEVEL_ASSIGN_OR_RETURN(const int64_t previous_us, im.PushKeyframe(keyframe_timestamp_us));
  im.UpdateHistories(tracks, previous_us, keyframe_timestamp_us);
  const std::vector<bool> gap_within = im.GapsWithin();

  // Every track's fallback; the windows of those that can be refined.
  std::vector<Result> results(tracks.size());
  std::vector<size_t> refine;              // indices into tracks
  std::vector<estimation::Track> windows;  // their boxes in the final ego frame
  for (size_t i = 0; i < tracks.size(); ++i) {
    im.SetFallback(tracks[i], im.tracks.at(tracks[i].track_id), &results[i]);
    std::optional<estimation::Track> window = im.WindowOf(tracks[i], gap_within, &results[i]);
    if (!window) continue;
    refine.push_back(i);
    windows.push_back(*std::move(window));
  }
  if (refine.empty()) return results;

  // Batched inference; each refined result overwrites its fallback.
  torch::NoGradGuard no_grad;
  Impl::BatchContext ctx = im.MakeBatchContext(tracks, refine, windows);
  for (size_t begin = 0; begin < refine.size(); begin += im.options.batch_size) {
    const size_t n = std::min<size_t>(im.options.batch_size, refine.size() - begin);
    BEVEL_ASSIGN_OR_RETURN(const Impl::Batch batch, im.BuildBatch(windows, begin, n, &ctx));
    im.StoreBatch(im.ForwardBatch(batch, begin, &ctx), batch, refine, begin, &results);
  }
  return results;
}

}  // namespace bevel::refiner
