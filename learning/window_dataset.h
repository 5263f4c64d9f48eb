// Windows as model inputs (SPEC.md sections 4-6): for every window, per frame, the keyframe's
// full BEV, a crop around the noisy box, and the 10 box features; the prior and the target.
//
// Build() rasterizes each keyframe's BEV once (windows share keyframes) and keeps its
// crop-sweep points, so that crops can follow freshly drawn noisy boxes every epoch.
// Ground truth enters only through the noise model and the label: crops, box features and
// the prior come from the noisy boxes.
//
//   auto data = WindowDataset::Build(nusc, windows, input, model, threads, progress);
//   Normalization norm = (*data)->ComputeNormalization(noise_config);
//   (*data)->SetNormalization(norm);
//   Sample s = (*data)->MakeSample(i, BoxNoise(noise_config), &crop_rasterizer);
#ifndef BEVEL_LEARNING_WINDOW_DATASET_H_
#define BEVEL_LEARNING_WINDOW_DATASET_H_

#include <array>
#include <cstdint>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "Eigen/Core"
#include "absl/status/statusor.h"
#include "base/geometry/rigid_transform.h"
#include "datasets/nuscenes/nuscenes.h"
#include "datasets/nuscenes/point_cloud.h"
#include "datasets/nuscenes/windows.pb.h"
#include "estimation/box_noise.h"
#include "estimation/track.h"
#include "estimation/window_tracks.h"
#include "learning/learning.pb.h"
#include "perception/bev/bev_rasterizer.h"

namespace bevel::learning {

struct Keyframe {
  int32_t sample = 0;
  std::vector<float> bev;  // C x H x W, normalized once SetNormalization ran
  // The crop sweeps' points (x, y, z, intensity in the keyframe's ego frame), grouped by
  // square tiles of kCropTileM so that a crop reads only the tiles it overlaps: tile (i, j)
  // (row-major from the tile_origin corner, tile_cols wide) holds the points
  // [tile_begin[t], tile_begin[t + 1]) in their original order.
  std::vector<float> crop_points;
  std::vector<uint32_t> tile_begin;
  double tile_origin_x = 0, tile_origin_y = 0;
  int tile_rows = 0, tile_cols = 0;
  static constexpr double kCropTileM = 8.0;
  // The keyframe sweep's points (x, y, z, keyframe ego frame), for the LiDAR prior only.
  std::vector<float> prior_xyz;
  // Appends to `out` the points of the tiles that overlap the square of half side `radius_m`
  // around (x, y), a run of crop_points per tile row (pointers into this keyframe).
  void SpansNear(double x, double y, double radius_m, std::vector<bev::PointSpan>* out) const;
};

// Groups `xyzi` by tiles (see Keyframe) into `kf`, dropping every point farther than
// `range_m` from the origin along x or y (InputConfig.crop_point_range_m): the tile grid is at
// most (2 range_m / kCropTileM + 1)^2 whatever the points.
void TileCropPoints(std::vector<float> xyzi, double range_m, Keyframe* kf);

struct DatasetFrame {
  int32_t keyframe = 0;  // into keyframes()
  // The target keyframe's ego frame (the final one's, causal) to this frame's, in the plane:
  // p_k = R(theta) p + t.
  double theta_rad = 0, tx_m = 0, ty_m = 0;
};

struct DatasetWindow {
  nuscenes::Window window;
  estimation::Track truth;  // for the noise model and scoring only
  // A tracker's boxes for this window (estimation::WindowTracks.given_input): every sample
  // takes them as they are, under any noise. Absent: samples draw noise on `truth`.
  std::optional<estimation::Track> given_input;
  std::vector<DatasetFrame> frames;
  Eigen::Vector2d label = Eigen::Vector2d::Zero();
};

// One window's model inputs, normalized, and what is needed to turn the output into a
// velocity and to score it.
struct Sample {
  size_t index = 0;
  std::vector<int32_t> keyframes;  // T
  std::vector<float> crops;        // T x C x S x S
  std::vector<float> boxes;        // T x 10
  // The window's own frames: valid_frames of the T, followed by pad_back padding frames. A
  // window shorter than T (at least InputConfig.min_frames) is padded at the front by repeating
  // its first frame's keyframe, crop and box features, and, where an offline window has fewer
  // frames after its target than the model, at the back by repeating its last (PadFrames), so
  // that the target keeps its place; the model masks the padding.
  int valid_frames = 0;
  int pad_back = 0;
  std::array<float, 2> target{};  // normalized
  Eigen::Vector2d prior = Eigen::Vector2d::Zero();
  Eigen::Vector2d label = Eigen::Vector2d::Zero();
  estimation::Track noisy;
  // Not OK when a keyframe could not be loaded (only when keyframes are streamed); Collate
  // refuses such a sample.
  absl::Status status;
};

using ProgressFn = std::function<void(size_t done, size_t total)>;

class WindowDataset {
 public:
  // `input` and `model` resolved. Errors name the window and the point file.
  static absl::StatusOr<std::unique_ptr<WindowDataset>> Build(
      const nuscenes::NuScenes& nusc, const std::vector<const nuscenes::Window*>& windows,
      const InputConfig& input, const ModelConfig& model, int num_threads,
      const ProgressFn& progress = nullptr);
  // The same over a run's resolved windows, whose truth tracks it takes as they are.
  static absl::StatusOr<std::unique_ptr<WindowDataset>> Build(
      const nuscenes::NuScenes& nusc, const std::vector<estimation::WindowTracks>& windows,
      const InputConfig& input, const ModelConfig& model, int num_threads,
      const ProgressFn& progress = nullptr);

  // Sharded preparation: writes the BEV cache (input.bev_cache_dir, which must be set) of the
  // keyframes of `windows` whose number in Build's order is shard modulo num_shards, and keeps
  // nothing. Shards write disjoint files; every file is the one Build would write. Returns how
  // many keyframes the shard covers (cached before or written now), and of how many in all.
  static absl::StatusOr<std::pair<size_t, size_t>> FillBevCache(
      const nuscenes::NuScenes& nusc, const std::vector<const nuscenes::Window*>& windows,
      const InputConfig& input, const ModelConfig& model, int shard, int num_shards,
      int num_threads, const ProgressFn& progress = nullptr);

  // The windows at `indices` (into this dataset), sharing its keyframes: no BEV is built again.
  // The dataset must be normalized; the subset is too.
  absl::StatusOr<std::unique_ptr<WindowDataset>> Subset(const std::vector<size_t>& indices) const;

  size_t size() const { return windows_.size(); }
  const DatasetWindow& window(size_t i) const { return windows_[i]; }
  // Every keyframe; when streamed (InputConfig.keyframe_memory_mib > 0) only `sample` is set
  // here, and GetKeyframe has the rest.
  const std::vector<Keyframe>& keyframes() const { return *keyframes_; }
  bool streamed() const { return input_.keyframe_memory_mib() > 0; }
  // Keyframe k whole (its BEV normalized once SetNormalization ran): the one in memory, or
  // loaded now or kept from before when streamed. Thread-safe. The nuScenes object Build read
  // must outlive a streamed dataset.
  absl::StatusOr<std::shared_ptr<const Keyframe>> GetKeyframe(int32_t k) const;
  // Streamed keyframes held now, and their bytes: at most keyframe_memory_mib, or one.
  size_t keyframes_held() const;
  size_t keyframe_bytes_held() const;
  int channels() const { return channels_; }
  int bev_cells() const { return bev_cells_; }
  int crop_cells() const { return crop_cells_; }
  int num_frames() const { return input_.num_frames(); }
  const InputConfig& input() const { return input_; }

  // Training-split statistics under `noise` (one draw per window): BEV channels over occupied
  // keyframe cells, crop channels over occupied crop cells, box features and targets.
  absl::StatusOr<Normalization> ComputeNormalization(const estimation::NoiseConfig& noise,
                                                     int num_threads) const;
  // Normalizes the BEVs in place and every later sample's crops, boxes and target. Once.
  absl::Status SetNormalization(const Normalization& normalization);

  // Window i under `noise` (drawn for its window id). Thread-safe given one crop rasterizer
  // (bev::CropGridConfig of the input) per thread.
  Sample MakeSample(size_t i, const estimation::BoxNoise& noise,
                    bev::BevRasterizer* crop_rasterizer) const;
  // Window i with the given input boxes (a detector's, say) instead of noisy ground truth,
  // one per frame of the window. Samples are padded to num_frames() (Sample.valid_frames).
  Sample MakeSampleFromTrack(size_t i, const estimation::Track& boxes,
                             bev::BevRasterizer* crop_rasterizer) const;
  // The model's normalized output as a velocity in the final ego frame, m/s.
  Eigen::Vector2d Decode(const float output[2], const Sample& sample) const;

  bev::BevConfig crop_grid() const { return bev::CropGridConfig(input_.bev(), input_.crop()); }

 private:
  WindowDataset(const InputConfig& input, const ModelConfig& model);
  static absl::StatusOr<std::unique_ptr<WindowDataset>> Build(
      const nuscenes::NuScenes& nusc, const std::vector<const nuscenes::Window*>& windows,
      const std::function<absl::StatusOr<estimation::Track>(size_t)>& truth_of,
      const std::function<std::optional<estimation::Track>(size_t)>& given_input_of,
      const InputConfig& input, const ModelConfig& model, int num_threads,
      const ProgressFn& progress);
  // Window i's input boxes: the given ones, or `noise` drawn on its truth for its id.
  estimation::Track InputOf(size_t i, const estimation::BoxNoise& noise) const;
  // Crops, box features, prior and target of a noisy track; crops and box features
  // normalized with `normalization` when given (FillWindowInputs), the target never.
  void Fill(size_t i, const estimation::Track& noisy, const Normalization* normalization,
            bev::BevRasterizer* crop_rasterizer, Sample* sample) const;

  // Keyframe k's BEV (normalized when streamed and normalized_) and crop points, from files.
  absl::Status LoadKeyframe(int32_t k, Keyframe* out) const;

  InputConfig input_;
  ModelConfig model_;
  const nuscenes::NuScenes* nusc_ = nullptr;
  std::string bev_key_;  // the BEV cache's key for this BEV config
  int channels_ = 0, bev_cells_ = 0, crop_cells_ = 0;
  // Shared with subsets (Subset), which take them as they are.
  std::shared_ptr<std::vector<Keyframe>> keyframes_ = std::make_shared<std::vector<Keyframe>>();
  std::vector<DatasetWindow> windows_;
  bool normalized_ = false;
  Normalization normalization_;

  // Streamed keyframes, most recently used first.
  struct Cached {
    std::shared_ptr<const Keyframe> keyframe;
    std::list<int32_t>::iterator position;
  };
  mutable std::mutex cache_mutex_;
  mutable std::list<int32_t> recency_;
  mutable std::unordered_map<int32_t, Cached> cache_;
  mutable size_t cache_bytes_ = 0;
};

// The 10 box features of SPEC.md section 6, T x 10 row-major: x, y, z, l, w, h, yaw, dt,
// vx, vy, with v_k the difference to the previous frame (forward difference at k = 0).
std::vector<float> BoxFeatures(const estimation::Track& noisy, double min_dt_s);

// One window's crops, box features and prior from its frames' keyframes (keyframes[k] is
// frames[k]'s), under the noisy boxes `noisy` (target keyframe's ego frame), one per frame: as
// many frames as the window has, unpadded. The prior is at frame `target` (-1: the last, a
// causal window's; an offline window's target has frames after it). With `normalization` the crops
// (normalized as they are rasterized) and box features come out normalized, the target untouched;
// without, raw. WindowDataset and the online refiner (learning/refiner) both build samples with it,
// so that they give the same inputs. `crop_frames`, when given, says which frames' crops to
// rasterize (the others are left 0): the refiner keeps the crops' embeddings of earlier frames.
void FillWindowInputs(const InputConfig& input, const ModelConfig& model,
                      const std::vector<const Keyframe*>& keyframes,
                      const std::vector<DatasetFrame>& frames, const estimation::Track& noisy,
                      const Normalization* normalization, bev::BevRasterizer* crop_rasterizer,
                      Sample* s, const std::vector<bool>* crop_frames = nullptr, int target = -1);

// Pads a filled sample of n <= num_frames frames to num_frames (see Sample.valid_frames) so
// that its target frame (`target`, an index into its own frames; -1: the last) lands at
// num_frames - 1 - num_future_frames: at the front, and at the back for an offline window with
// fewer than num_future_frames after its target. A whole one only gets valid_frames set. A
// sample with more frames before or after its target than that allows is left unpadded, for
// Collate to refuse.
void PadFrames(int num_frames, Sample* s, int num_future_frames = 0, int target = -1);

// The model's normalized output as a velocity (final ego frame, m/s) given the sample's prior.
Eigen::Vector2d DecodeVelocity(const Normalization& normalization, const ModelConfig& model,
                               const float output[2], const Eigen::Vector2d& prior);
// The covariance head's output (log l11, log l22, l21 of the normalized target's Cholesky
// factor, model.h GaussianNll) as the velocity's covariance, final ego frame, (m/s)^2: the
// normalization's per-axis std scales it (the prior adds no variance: the input fixes it), and
// `scale` (CheckpointMeta.covariance_scale) multiplies it.
Eigen::Matrix2d DecodeCovariance(const Normalization& normalization, const float output[3],
                                 double scale);

// The planar transform of every frame from the target frame's ego frame (p_k = R p + t), given
// each frame's T_global_from_ego; `target` -1 is the last frame (causal windows).
void SetFrameTransforms(const std::vector<geometry::RigidTransform>& global_from_ego,
                        std::vector<DatasetFrame>* frames, int target = -1);

// A keyframe's crop points (tiled) and, for the LiDAR prior, its keyframe-sweep points, from the
// crop sweeps accumulated in its ego frame.
void SetKeyframePoints(const ModelConfig& model, const InputConfig& input,
                       nuscenes::PointCloud crop_cloud, Keyframe* kf);

// A seed for (base, epoch) draws that differ from the evaluation draw.
uint64_t EpochNoiseSeed(uint64_t base_seed, int epoch);

}  // namespace bevel::learning

#endif  // BEVEL_LEARNING_WINDOW_DATASET_H_
