// The BEV of a keyframe (SPEC.md section 4) and target crops (section 5), rasterized from
// float32 points (x, y, z, intensity; stride floats per point) in a metric frame: the
// keyframe's ego frame for the BEV, that same frame plus a box pose for a crop.
//
// Channels, in order: 0 log1p(count); 1 mean z; 2 max z; 3 min z; 4 max z - min z;
// 5 mean intensity / 255; 6.. log1p(count) per height bin. Every channel of an empty cell is 0.
// Cell of a point: row = floor((extent/2 - x) / cell), col = floor((extent/2 - y) / cell)
// (+x up the image, +y to the left), computed in double precision from the float32 values.
//
//   BevRasterizer bev(config);
//   BevImage image;
//   bev.Rasterize(cloud.xyzi.data(), cloud.size(), 4, &image);  // image.at(c, row, col)
#ifndef BEVEL_PERCEPTION_BEV_BEV_RASTERIZER_H_
#define BEVEL_PERCEPTION_BEV_BEV_RASTERIZER_H_

#include <cstddef>
#include <cstdint>
#include <vector>

#include "absl/status/status.h"
#include "perception/bev/bev.pb.h"

namespace bevel::bev {

inline constexpr int kBaseChannels = 6;

// Channels x rows x cols, row-major (C, H, W), float32.
struct BevImage {
  int channels = 0, rows = 0, cols = 0;
  std::vector<float> data;
  float at(int c, int r, int k) const {
    return data[(static_cast<size_t>(c) * rows + r) * cols + k];
  }
  size_t plane() const { return static_cast<size_t>(rows) * cols; }
};

// Fills proto defaults in explicitly and checks ranges; errors name the field.
absl::Status ResolveBevConfig(BevConfig* config);
absl::Status ResolveCropConfig(CropConfig* config);

int NumChannels(const BevConfig& config);

// The memory of one keyframe's BEV grid (float channels), MiB.
double BevMib(const BevConfig& config);

// The grid's cells per side, extent_m / cell_size_m, for a resolved config (ResolveBevConfig
// checks that it is a whole number): the one home of that fact.
int BevCells(const BevConfig& config);

// A run of points (stride floats each), e.g. one tile of a keyframe's points near a crop.
struct PointSpan {
  const float* points = nullptr;
  size_t count = 0;
};

// Rasterizes points into a square grid. Reuses its scratch memory between calls (so one
// rasterizer per thread).
class BevRasterizer {
 public:
  explicit BevRasterizer(const BevConfig& config);  // `config` must be resolved
  int size_cells() const { return size_; }
  int channels() const { return kBaseChannels + bins_; }

  // The full BEV: points in the grid's own frame.
  void Rasterize(const float* points, size_t count, size_t stride, BevImage* out);

  // A crop: each point is first moved into the box frame (origin at (center_x, center_y),
  // +x along yaw) in double precision; z is kept.
  void RasterizeCrop(const float* points, size_t count, size_t stride, double center_x,
                     double center_y, double yaw_rad, BevImage* out);

  // The same crop from several runs of points, written into `out` (channels() x size_cells()^2
  // floats, C, H, W), with no copy of the points or of the image. With `stats` every occupied
  // cell comes out normalized, the same floats as Normalize gives; an error when its channels
  // differ.
  absl::Status RasterizeCrop(const std::vector<PointSpan>& spans, size_t stride, double center_x,
                             double center_y, double yaw_rad, const ChannelStats* stats,
                             float* out);

 private:
  struct Cell {
    uint32_t count;
    float max_z, min_z;
    double sum_z, sum_intensity;
  };
  void Begin();
  void Add(double u, double v, float z, float intensity);
  void AddCropPoints(const PointSpan& span, size_t stride, double center_x, double center_y,
                     double yaw_rad);
  // Writes the plane-major image into `out` (zeroed first); when `mean` is given, each occupied
  // cell's channel k as (v - mean[k]) / std[k].
  void Finish(float* out, const double* mean, const double* std);

  BevConfig config_;
  int size_ = 0, bins_ = 0;
  double half_extent_ = 0, inv_cell_ = 0, inv_bin_ = 0;
  double cell_ = 0, bin_size_ = 0, min_z_ = 0, max_z_ = 0, bin_min_z_ = 0;
  std::vector<int32_t> slot_of_cell_;  // -1: empty this frame
  std::vector<int32_t> touched_;       // cells in first-touch order
  std::vector<Cell> cells_;            // by slot
  std::vector<uint32_t> bin_counts_;   // by slot * bins
  std::vector<double> norm_mean_, norm_std_;
};

// A rasterizer for crops from a CropConfig, sharing the BEV's channel definitions.
BevConfig CropGridConfig(const BevConfig& bev, const CropConfig& crop);

// Per-channel statistics over occupied cells, accumulated in double precision.
class ChannelStatsAccumulator {
 public:
  explicit ChannelStatsAccumulator(int channels) : sum_(channels), sum_sq_(channels) {}
  void Add(const BevImage& image);
  ChannelStats Finish() const;

 private:
  int64_t cells_ = 0;
  std::vector<double> sum_, sum_sq_;
};

// (x - mean) / std per channel, for occupied cells only: empty cells stay 0, as the network
// must tell them apart. A std of 0 is taken as 1.
absl::Status Normalize(const ChannelStats& stats, BevImage* image);

}  // namespace bevel::bev

#endif  // BEVEL_PERCEPTION_BEV_BEV_RASTERIZER_H_
