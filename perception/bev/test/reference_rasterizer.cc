#include "perception/bev/test/reference_rasterizer.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace bevel::bev {

ReferenceBevRasterizer::ReferenceBevRasterizer(const BevConfig& config) : config_(config) {
  size_ = static_cast<int>(std::lround(config.extent_m() / config.cell_size_m()));
  bins_ = config.num_height_bins();
  half_extent_ = 0.5 * config.extent_m();
  inv_cell_ = 1.0 / config.cell_size_m();
  slot_of_cell_.assign(static_cast<size_t>(size_) * size_, -1);
}

void ReferenceBevRasterizer::Begin() {
  for (int32_t cell : touched_) slot_of_cell_[cell] = -1;
  touched_.clear();
  cells_.clear();
  bin_counts_.clear();
}

inline void ReferenceBevRasterizer::Add(double u, double v, float z, float intensity) {
  // SPEC.md: indices from the float32 values in double precision, by the formula's division
  // (a multiply by the inverse would move points that sit on a cell edge).
  const double row_f = std::floor((half_extent_ - u) / config_.cell_size_m());
  const double col_f = std::floor((half_extent_ - v) / config_.cell_size_m());
  if (!(row_f >= 0 && row_f < size_ && col_f >= 0 && col_f < size_)) return;
  const double zd = z;
  if (!(zd >= config_.min_z_m() && zd <= config_.max_z_m())) return;
  const int32_t cell = static_cast<int32_t>(row_f) * size_ + static_cast<int32_t>(col_f);
  int32_t slot = slot_of_cell_[cell];
  if (slot < 0) {
    slot = static_cast<int32_t>(cells_.size());
    slot_of_cell_[cell] = slot;
    touched_.push_back(cell);
    cells_.push_back({0, -std::numeric_limits<float>::infinity(),
                      std::numeric_limits<float>::infinity(), 0.0, 0.0});
    bin_counts_.resize(bin_counts_.size() + bins_, 0);
  }
  Cell& c = cells_[slot];
  ++c.count;
  c.sum_z += zd;
  c.sum_intensity += intensity;
  c.max_z = std::max(c.max_z, z);
  c.min_z = std::min(c.min_z, z);
  const double bin_f = std::floor((zd - config_.bin_min_z_m()) / config_.bin_size_m());
  const int bin = bin_f < 0 ? 0 : bin_f >= bins_ ? bins_ - 1 : static_cast<int>(bin_f);
  ++bin_counts_[static_cast<size_t>(slot) * bins_ + bin];
}

void ReferenceBevRasterizer::Finish(BevImage* out) {
  out->channels = kBaseChannels + bins_;
  out->rows = out->cols = size_;
  const size_t plane = static_cast<size_t>(size_) * size_;
  out->data.assign(plane * out->channels, 0.0f);
  float* d = out->data.data();
  for (size_t s = 0; s < touched_.size(); ++s) {
    const size_t cell = static_cast<size_t>(touched_[s]);
    const Cell& c = cells_[s];
    d[cell] = static_cast<float>(std::log1p(static_cast<double>(c.count)));
    d[plane + cell] = static_cast<float>(c.sum_z / c.count);
    d[2 * plane + cell] = c.max_z;
    d[3 * plane + cell] = c.min_z;
    d[4 * plane + cell] = static_cast<float>(static_cast<double>(c.max_z) - c.min_z);
    d[5 * plane + cell] = static_cast<float>(c.sum_intensity / c.count / 255.0);
    const uint32_t* bins = &bin_counts_[s * bins_];
    for (int b = 0; b < bins_; ++b) {
      if (bins[b] != 0) {
        d[(kBaseChannels + b) * plane + cell] =
            static_cast<float>(std::log1p(static_cast<double>(bins[b])));
      }
    }
  }
}

void ReferenceBevRasterizer::Rasterize(const float* points, size_t count, size_t stride,
                                       BevImage* out) {
  Begin();
  for (size_t i = 0; i < count; ++i) {
    const float* p = points + i * stride;
    Add(p[0], p[1], p[2], p[3]);
  }
  Finish(out);
}

void ReferenceBevRasterizer::RasterizeCrop(const float* points, size_t count, size_t stride,
                                           double center_x, double center_y, double yaw_rad,
                                           BevImage* out) {
  Begin();
  const double c = std::cos(yaw_rad), s = std::sin(yaw_rad);
  // Anything farther than the crop's half diagonal cannot land in it.
  // A cheap float test first, with a margin for its rounding; the exact work is in double.
  const float reach = static_cast<float>(half_extent_ * M_SQRT2 + 0.01);
  const float x_lo = static_cast<float>(center_x) - reach,
              x_hi = static_cast<float>(center_x) + reach;
  const float y_lo = static_cast<float>(center_y) - reach,
              y_hi = static_cast<float>(center_y) + reach;
  const float fcx = static_cast<float>(center_x), fcy = static_cast<float>(center_y);
  const float fc = static_cast<float>(c), fs = static_cast<float>(s);
  const float half = static_cast<float>(half_extent_ + 0.01);
  for (size_t i = 0; i < count; ++i) {
    const float* p = points + i * stride;
    if (p[0] < x_lo || p[0] > x_hi || p[1] < y_lo || p[1] > y_hi) continue;
    // The rotated square in float, with a margin, before the exact double-precision work.
    const float fx = p[0] - fcx, fy = p[1] - fcy;
    if (std::abs(fc * fx + fs * fy) > half || std::abs(fc * fy - fs * fx) > half) continue;
    const double dx = p[0] - center_x, dy = p[1] - center_y;
    Add(c * dx + s * dy, -s * dx + c * dy, p[2], p[3]);
  }
  Finish(out);
}

}  // namespace bevel::bev
