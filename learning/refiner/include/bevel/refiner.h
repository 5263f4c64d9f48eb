// bevel's online velocity refiner: feed it the LiDAR stream sweep by sweep and, at every
// keyframe, the tracks your tracker reports; it returns each track's refined velocity in the
// same call. It needs no ground truth, no nuScenes dataroot and no LibTorch in your code: this
// header uses the C++17 standard library and Abseil's Status only, and libbevel_refiner.so
// exports nothing else (learning/refiner/README.md).
//
//   bevel::refiner::Options options;
//   options.T_ego_from_lidar = my_calibration;
//   auto refiner = bevel::refiner::Refiner::Create("checkpoint.pt", options);
//   if (!refiner.ok()) ...
//   for each LiDAR sweep:     (*refiner)->AddSweep(xyzi, n, T_global_from_ego, timestamp_us);
//   at each keyframe sweep:   auto results = (*refiner)->Refine(timestamp_us, tracks);
//
// Frames and units. "global" is your map/world frame, "ego" the vehicle frame at a sweep's
// timestamp, "lidar" the sensor frame; metres, radians, seconds, m/s, microseconds. Poses are
// stored as nuScenes stores them: p_parent = R(rotation_wxyz) p_child + translation_m.
//
// What it computes. For a track seen at the last n keyframes in a row, min_frames() <= n, the
// model of the checkpoint corrects an estimate (the prior the checkpoint was trained with:
// finite difference, Kalman + RTS, the LiDAR box refit, or the tracker's own velocity_mps with
// the DETECTOR prior) from the track's last min(n, num_frames()) boxes, the keyframes'
// bird's-eye views and crops around the boxes, exactly as bevel's offline evaluation does for
// such a window (a window shorter than num_frames() is padded and masked). Checkpoints from
// before min_frames need all num_frames() keyframes. Each keyframe's BEV
// is built from the `nsweeps()` sweeps ending at it and encoded once, then shared by every
// track and every later window that contains it.
//
// Memory (bounded; BytesHeld() reports it). With P the largest sweep's point count:
//  - sweeps: the last max(BEV, crop) nsweeps sweeps, 16 B per point (nsweeps() x P x 16 B);
//  - keyframes: the last T, each its BEV embedding (bev_embed_dim floats) and its crop
//    sweeps' points (crop nsweeps x P x 16 B, plus 12 B per keyframe-sweep point with the
//    LiDAR prior);
//  - tracks: T boxes per track given at the last keyframe, and with reuse_crop_embeddings up to
//    T crop embeddings (crop_embed_dim floats each); a track missing from a Refine call
//    is forgotten (its history starts again when it comes back).
// Options bound P (max_points_per_sweep) and the tracks per call (max_tracks).
//
// Threading. A Refiner is not thread-safe: call it from one thread at a time (one stream per
// refiner). Separate refiners share nothing and may run on separate threads at once. Each
// call uses Options::num_threads threads for the crops; LibTorch's own intra-op thread count
// is process-wide, and Create sets it to num_threads when Options::set_torch_threads is true.
#ifndef BEVEL_REFINER_H_
#define BEVEL_REFINER_H_

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace bevel::refiner {

// A rigid transform, p_parent = R(rotation_wxyz) p_child + translation_m (nuScenes' poses).
// The rotation must be a unit quaternion (within 1e-3).
struct Pose {
  std::array<double, 4> rotation_wxyz = {1.0, 0.0, 0.0, 0.0};
  std::array<double, 3> translation_m = {0.0, 0.0, 0.0};
};

// A 3D box in the global frame, as a nuScenes results file has it: centre, size as (width,
// length, height), length along the box's +x, and rotation.
struct Box {
  std::array<double, 3> center_m = {0.0, 0.0, 0.0};
  std::array<double, 3> size_wlh_m = {0.0, 0.0, 0.0};
  std::array<double, 4> rotation_wxyz = {1.0, 0.0, 0.0, 0.0};
};

// One track at one keyframe, as a tracker reports it.
struct Track {
  std::string track_id;  // stable across keyframes while the tracker follows the object
  Box box;               // global frame
  double score = 1.0;    // the tracker's confidence, [0, 1]; reported back, not used
  // The tracker's own velocity (global vx, vy, m/s): the fallback when the refiner cannot
  // refine, and with a DETECTOR-prior checkpoint the velocity the model corrects (then give it
  // at every keyframe: a track seen once is refined only with it).
  std::optional<std::array<double, 2>> velocity_mps;
};

enum class Outcome {
  kRefined,       // the model's velocity
  kShortHistory,  // fewer than min_frames() consecutive keyframes yet (or one, with no velocity)
  kKeyframeGap,   // two of the window's keyframes are more than max_keyframe_gap_s apart
  kOutOfRange,    // the box's centre lies outside the model's BEV grid at this keyframe
  kNonFinite,     // the model or its prior gave a non-finite velocity
};
// "refined", "short_history", "keyframe_gap", "out_of_range", "non_finite".
const char* OutcomeName(Outcome outcome);

// Where a result's velocity came from.
enum class VelocitySource {
  kModel,             // refined
  kTracker,           // fallback: the track's own velocity_mps
  kFiniteDifference,  // fallback: its last two boxes, when the tracker gave no velocity
  kNone,              // fallback: nothing; velocity_mps is NaN and has_velocity false
};
const char* VelocitySourceName(VelocitySource source);

struct Result {
  std::string track_id;
  Outcome outcome = Outcome::kShortHistory;
  VelocitySource source = VelocitySource::kNone;
  bool has_velocity = false;
  std::array<double, 2> velocity_mps = {0.0, 0.0};  // global vx, vy
  // The classical estimate the model corrected (global, m/s); set only when refined.
  std::optional<std::array<double, 2>> prior_mps;
  // The refined velocity's covariance, global frame, (m/s)^2, as {xx, xy, yy}: set only when
  // refined by a model trained with a covariance head (ModelConfig.uncertainty; the model's
  // Gaussian, calibrated on val where its checkpoint says so). A tracker fuses the velocity
  // as a measurement with it (estimation/fused_tracker.h does).
  std::optional<std::array<double, 3>> velocity_covariance_mps2;
  // The shape of the velocity's distribution with that covariance: 0 a Gaussian, else a Student
  // t of this many degrees of freedom (heavier tails, fitted on val with the covariance's scale).
  double velocity_dof = 0;
  int history_frames = 0;  // consecutive keyframes of this track, this one included
  std::string reason;      // why it fell back, in words; empty when refined
};

struct Options {
  // AddSweep's points are in the LiDAR frame; this is the LiDAR's pose in the ego frame.
  Pose T_ego_from_lidar;
  // Points with |x| < min_distance_m and |y| < min_distance_m in the LiDAR frame are dropped
  // (the nuScenes devkit's remove_close, which bevel's training data went through).
  double min_distance_m = 1.0;
  // Threads for the crops of one call (1..256).
  int num_threads = 1;
  // Whether Create sets LibTorch's process-wide intra-op thread count to num_threads.
  bool set_torch_threads = false;
  // Keyframes further apart than this break a window (nuScenes keyframes are 0.5 s apart).
  double max_keyframe_gap_s = 0.75;
  // Bounds on the input: larger sweeps and calls with more tracks are refused.
  int64_t max_points_per_sweep = int64_t{1} << 20;
  int max_tracks = 1000;
  // Windows per model call.
  int batch_size = 32;
  // false: every window's keyframes are rebuilt from the sweeps for every track, as the
  // paper's offline code does per sample. The same results, far slower; for comparison only.
  bool share_keyframes = true;
  // true (with shared keyframes): a frame's crop embedding is computed once per track and kept
  // while the frame is in the track's window, so a call rasterizes and encodes about one crop
  // a track instead of T. A kept crop was centred from its box through the transforms of the
  // call that made it, not of the current one: the velocities differ from recomputing every
  // crop (false, as the offline Predictor does) where a point lands in the next cell over
  // (measured: at most 7e-5 m/s with random weights, 0.064 m/s on one of the demo's 831
  // refined boxes with its trained model, median 0.0006 of the 626 that moved; docs/demo.md).
  bool reuse_crop_embeddings = true;
};

// Bytes the refiner holds now, by kind (see the memory contract above).
struct MemoryUse {
  size_t sweep_bytes = 0;
  size_t keyframe_bytes = 0;
  size_t track_bytes = 0;
  size_t total() const { return sweep_bytes + keyframe_bytes + track_bytes; }
};

class Refiner {
 public:
  // Loads a bevel checkpoint (learning/checkpoint.h's format, e.g. runs/demo/checkpoint.pt).
  // Errors name the file or the option.
  static absl::StatusOr<std::unique_ptr<Refiner>> Create(const std::string& checkpoint_path,
                                                         const Options& options = {});
  ~Refiner();
  Refiner(const Refiner&) = delete;
  Refiner& operator=(const Refiner&) = delete;

  // One LiDAR sweep: `num_points` points of 4 floats (x, y, z in the LiDAR frame, m; intensity)
  // at `points_xyzi`, taken at `timestamp_us`, when the ego pose was `T_global_from_ego`.
  // Timestamps must increase. A non-finite point, pose or too large a sweep is an
  // InvalidArgument error naming the point and the field; the refiner is then unchanged.
  absl::Status AddSweep(const float* points_xyzi, size_t num_points, const Pose& T_global_from_ego,
                        int64_t timestamp_us);

  // The keyframe whose sweep was added with `keyframe_timestamp_us` (the latest sweep so far),
  // with the tracks the tracker reports at it: one result per track, in their order. Keyframe
  // timestamps must increase. Track ids must be unique and non-empty, boxes finite with
  // positive sizes and unit rotations; otherwise an InvalidArgument error names the track and
  // the field, and the refiner is unchanged.
  absl::StatusOr<std::vector<Result>> Refine(int64_t keyframe_timestamp_us,
                                             const std::vector<Track>& tracks);

  // Forgets every sweep, keyframe and track: for a new scene.
  void Reset();
  // The same, with the LiDAR's calibration of a new log (Options::T_ego_from_lidar).
  absl::Status Reset(const Pose& T_ego_from_lidar);

  // The model's window T (keyframes), and the sweeps a keyframe's BEV stacks.
  int num_frames() const;
  // The fewest consecutive keyframes a track needs to be refined (the checkpoint's
  // InputConfig.min_frames; num_frames() for checkpoints from before it).
  int min_frames() const;
  int nsweeps() const;
  // The devkit detection classes ("car", "pedestrian", ...) the checkpoint was trained on: the
  // classes a caller should refine with it. {"car"} for checkpoints from before they were
  // recorded, when only cars were trained.
  const std::vector<std::string>& classes() const;
  MemoryUse BytesHeld() const;

 private:
  struct Impl;
  explicit Refiner(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace bevel::refiner

#endif  // BEVEL_REFINER_H_
