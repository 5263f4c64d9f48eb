#include "perception/bev/bev_rasterizer.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "absl/base/attributes.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace bevel::bev {
namespace {

absl::Status Bad(const char* message, const char* field, double value) {
  return absl::InvalidArgumentError(absl::StrCat(message, ".", field, ": ", value, " is invalid"));
}

// Not yet known to be whole: ResolveBevConfig checks it.
double CellsPerSide(const BevConfig& c) { return c.extent_m() / c.cell_size_m(); }

}  // namespace

int BevCells(const BevConfig& config) {
  return static_cast<int>(std::lround(CellsPerSide(config)));
}

double BevMib(const BevConfig& c) {
  const double cells = CellsPerSide(c);
  return 4.0 * NumChannels(c) * cells * cells / (1 << 20);
}

absl::Status ResolveBevConfig(BevConfig* c) {
  c->set_extent_m(c->extent_m());
  c->set_cell_size_m(c->cell_size_m());
  c->set_min_z_m(c->min_z_m());
  c->set_max_z_m(c->max_z_m());
  c->set_bin_min_z_m(c->bin_min_z_m());
  c->set_bin_size_m(c->bin_size_m());
  c->set_num_height_bins(c->num_height_bins());
  c->set_nsweeps(c->nsweeps());
  c->set_max_bev_mib(c->max_bev_mib());
  if (!(c->cell_size_m() > 0) || !std::isfinite(c->cell_size_m())) {
    return Bad("BevConfig", "cell_size_m", c->cell_size_m());
  }
  if (!(c->extent_m() >= c->cell_size_m()) || !std::isfinite(c->extent_m())) {
    return Bad("BevConfig", "extent_m", c->extent_m());
  }
  if (!std::isfinite(c->min_z_m())) return Bad("BevConfig", "min_z_m", c->min_z_m());
  if (!std::isfinite(c->max_z_m())) return Bad("BevConfig", "max_z_m", c->max_z_m());
  if (!std::isfinite(c->bin_min_z_m())) return Bad("BevConfig", "bin_min_z_m", c->bin_min_z_m());
  if (c->max_bev_mib() < 1) return Bad("BevConfig", "max_bev_mib", c->max_bev_mib());
  const double cells = CellsPerSide(*c);
  // Checked before anything is allocated: the grid's memory for one keyframe.
  const double bev_mib = BevMib(*c);
  if (bev_mib > c->max_bev_mib() || cells > (1 << 15)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "BevConfig.extent_m / cell_size_m: %g m / %g m is %.0f x %.0f cells of %d channels, "
        "%.0f MiB per keyframe's BEV; the limit is BevConfig.max_bev_mib = %d MiB",
        c->extent_m(), c->cell_size_m(), cells, cells, NumChannels(*c), bev_mib, c->max_bev_mib()));
  }
  if (std::abs(cells - std::round(cells)) > 1e-6) {
    return absl::InvalidArgumentError(absl::StrCat("BevConfig.extent_m: ", c->extent_m(),
                                                   " is not a whole number of ", c->cell_size_m(),
                                                   " m cells"));
  }
  if (!(c->max_z_m() > c->min_z_m())) return Bad("BevConfig", "max_z_m", c->max_z_m());
  if (!(c->bin_size_m() > 0)) return Bad("BevConfig", "bin_size_m", c->bin_size_m());
  if (c->num_height_bins() < 1 || c->num_height_bins() > 64) {
    return Bad("BevConfig", "num_height_bins", c->num_height_bins());
  }
  if (c->nsweeps() < 1) return Bad("BevConfig", "nsweeps", c->nsweeps());
  return absl::OkStatus();
}

absl::Status ResolveCropConfig(CropConfig* c) {
  c->set_size_cells(c->size_cells());
  c->set_cell_size_m(c->cell_size_m());
  c->set_nsweeps(c->nsweeps());
  // 1024 cells a side is 16 times the default crop, and 0.1 GiB per crop and frame already.
  if (c->size_cells() < 1 || c->size_cells() > 1024) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "CropConfig.size_cells: %d must be in [1, 1024] (%.0f MiB per crop of 27 channels)",
        c->size_cells(), 4.0 * 27 * c->size_cells() * c->size_cells() / (1 << 20)));
  }
  if (!(c->cell_size_m() > 0) || !std::isfinite(c->cell_size_m())) {
    return Bad("CropConfig", "cell_size_m", c->cell_size_m());
  }
  if (c->nsweeps() < 1) return Bad("CropConfig", "nsweeps", c->nsweeps());
  return absl::OkStatus();
}

int NumChannels(const BevConfig& config) { return kBaseChannels + config.num_height_bins(); }

BevConfig CropGridConfig(const BevConfig& bev, const CropConfig& crop) {
  BevConfig out = bev;
  out.set_cell_size_m(crop.cell_size_m());
  out.set_extent_m(crop.size_cells() * crop.cell_size_m());
  out.set_nsweeps(crop.nsweeps());
  return out;
}

BevRasterizer::BevRasterizer(const BevConfig& config) : config_(config) {
  size_ = BevCells(config);
  bins_ = config.num_height_bins();
  half_extent_ = 0.5 * config.extent_m();
  inv_cell_ = 1.0 / config.cell_size_m();
  inv_bin_ = 1.0 / config.bin_size_m();
  // The proto's fields, read once: Add reads them for every point.
  cell_ = config.cell_size_m();
  bin_size_ = config.bin_size_m();
  min_z_ = config.min_z_m();
  max_z_ = config.max_z_m();
  bin_min_z_ = config.bin_min_z_m();
  slot_of_cell_.assign(static_cast<size_t>(size_) * size_, -1);
}

void BevRasterizer::Begin() {
  for (int32_t cell : touched_) slot_of_cell_[cell] = -1;
  touched_.clear();
  cells_.clear();
}

namespace {

// floor(a / d) for a grid of n cells, exactly as SPEC.md's division gives it, or -1 when that
// is outside [0, n): from a * inv_d (inv_d = 1 / d, d > 0), which is within a few ulps (about
// 4e-16 relative) of the rounded quotient and has its sign, so the two share their floor unless
// the product lies within the margin of an integer, where the division itself decides. The
// margin is a million times the error; NaN and infinities fall outside.
ABSL_ATTRIBUTE_ALWAYS_INLINE inline int CellOfQuotient(double a, double d, double inv_d, int n) {
  const double q = a * inv_d;
  if (!(q >= 0.0 && q < n + 1.0)) return -1;
  const int i = static_cast<int>(q);  // q >= 0: truncation is the floor
  const double frac = q - i;
  const double margin = 1e-9 * (1.0 + q);
  int cell = i;
  if (!(frac > margin && 1.0 - frac > margin)) {
    const double exact = std::floor(a / d);
    cell = exact >= 0 && exact < n ? static_cast<int>(exact) : -1;
  }
  return cell < n ? cell : -1;
}

// log1p(count) as a float, from a table for the counts a cell usually holds.
inline float Log1pCount(uint32_t count) {
  constexpr uint32_t kTable = 4096;
  static const std::vector<float>* const table = [] {
    auto* t = new std::vector<float>(kTable);
    for (uint32_t n = 0; n < kTable; ++n) {
      (*t)[n] = static_cast<float>(std::log1p(static_cast<double>(n)));
    }
    return t;
  }();
  return count < kTable ? (*table)[count]
                        : static_cast<float>(std::log1p(static_cast<double>(count)));
}

// Channel c's divisor: its standard deviation, or 1 for a constant channel.
double StdOf(const ChannelStats& stats, int c) { return stats.std(c) > 0 ? stats.std(c) : 1.0; }

}  // namespace

ABSL_ATTRIBUTE_ALWAYS_INLINE inline void BevRasterizer::Add(double u, double v, float z,
                                                            float intensity) {
  const double zd = z;
  if (!(zd >= min_z_ && zd <= max_z_)) return;
  // SPEC.md: indices from the float32 values in double precision, by the formula's division.
  const int row = CellOfQuotient(half_extent_ - u, cell_, inv_cell_, size_);
  if (row < 0) return;
  const int col = CellOfQuotient(half_extent_ - v, cell_, inv_cell_, size_);
  if (col < 0) return;
  const int32_t cell = row * size_ + col;
  int32_t slot = slot_of_cell_[cell];
  if (slot < 0) {
    slot = static_cast<int32_t>(cells_.size());
    slot_of_cell_[cell] = slot;
    touched_.push_back(cell);
    cells_.push_back({0, -std::numeric_limits<float>::infinity(),
                      std::numeric_limits<float>::infinity(), 0.0, 0.0});
    // Grown, never shrunk; a slot's bins are zeroed as it is taken, while they are in cache.
    const size_t needed = cells_.size() * static_cast<size_t>(bins_);
    if (bin_counts_.size() < needed) bin_counts_.resize(std::max(needed, 2 * bin_counts_.size()));
    std::fill_n(bin_counts_.begin() + (needed - bins_), bins_, 0u);
  }
  Cell& c = cells_[slot];
  ++c.count;
  c.sum_z += zd;
  c.sum_intensity += intensity;
  c.max_z = std::max(c.max_z, z);
  c.min_z = std::min(c.min_z, z);
  // Below the first bin: bin 0; at or above the last: the last (SPEC.md).
  const double below = zd - bin_min_z_;
  int bin = 0;
  if (below > 0) {
    bin = CellOfQuotient(below, bin_size_, inv_bin_, bins_);
    if (bin < 0) bin = bins_ - 1;
  }
  ++bin_counts_[static_cast<size_t>(slot) * bins_ + bin];
}

void BevRasterizer::Finish(float* d, const double* mean, const double* std) {
  const int channels = kBaseChannels + bins_;
  const size_t plane = static_cast<size_t>(size_) * size_;
  std::memset(d, 0, plane * channels * sizeof(float));
  float values[kBaseChannels];
  for (size_t s = 0; s < touched_.size(); ++s) {
    const size_t cell = static_cast<size_t>(touched_[s]);
    const Cell& c = cells_[s];
    values[0] = Log1pCount(c.count);
    values[1] = static_cast<float>(c.sum_z / c.count);
    values[2] = c.max_z;
    values[3] = c.min_z;
    values[4] = static_cast<float>(static_cast<double>(c.max_z) - c.min_z);
    values[5] = static_cast<float>(c.sum_intensity / c.count / 255.0);
    const uint32_t* bins = &bin_counts_[s * bins_];
    if (mean == nullptr) {
      for (int k = 0; k < kBaseChannels; ++k) d[k * plane + cell] = values[k];
      for (int b = 0; b < bins_; ++b) {
        if (bins[b] != 0) d[(kBaseChannels + b) * plane + cell] = Log1pCount(bins[b]);
      }
      continue;
    }
    // Normalize's arithmetic on the same floats (an empty bin's 0 included).
    for (int k = 0; k < channels; ++k) {
      const float v = k < kBaseChannels ? values[k] : Log1pCount(bins[k - kBaseChannels]);
      d[k * plane + cell] = static_cast<float>((v - mean[k]) / std[k]);
    }
  }
}

void BevRasterizer::Rasterize(const float* points, size_t count, size_t stride, BevImage* out) {
  Begin();
  for (size_t i = 0; i < count; ++i) {
    const float* p = points + i * stride;
    Add(p[0], p[1], p[2], p[3]);
  }
  out->channels = channels();
  out->rows = out->cols = size_;
  out->data.resize(out->plane() * out->channels);
  Finish(out->data.data(), nullptr, nullptr);
}

void BevRasterizer::AddCropPoints(const PointSpan& span, size_t stride, double center_x,
                                  double center_y, double yaw_rad) {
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
  for (size_t i = 0; i < span.count; ++i) {
    const float* p = span.points + i * stride;
    if (p[0] < x_lo || p[0] > x_hi || p[1] < y_lo || p[1] > y_hi) continue;
    // The rotated square in float, with a margin, before the exact double-precision work.
    const float fx = p[0] - fcx, fy = p[1] - fcy;
    if (std::abs(fc * fx + fs * fy) > half || std::abs(fc * fy - fs * fx) > half) continue;
    const double dx = p[0] - center_x, dy = p[1] - center_y;
    Add(c * dx + s * dy, -s * dx + c * dy, p[2], p[3]);
  }
}

void BevRasterizer::RasterizeCrop(const float* points, size_t count, size_t stride, double center_x,
                                  double center_y, double yaw_rad, BevImage* out) {
  out->channels = channels();
  out->rows = out->cols = size_;
  out->data.resize(out->plane() * out->channels);
  RasterizeCrop({PointSpan{points, count}}, stride, center_x, center_y, yaw_rad, nullptr,
                out->data.data())
      .IgnoreError();  // no stats, no error
}

absl::Status BevRasterizer::RasterizeCrop(const std::vector<PointSpan>& spans, size_t stride,
                                          double center_x, double center_y, double yaw_rad,
                                          const ChannelStats* stats, float* out) {
  const int n = channels();
  if (stats != nullptr && (stats->mean_size() != n || stats->std_size() != n)) {
    return absl::InvalidArgumentError(
        absl::StrCat("ChannelStats has ", stats->mean_size(), " channels, the crop ", n));
  }
  Begin();
  for (const PointSpan& span : spans) AddCropPoints(span, stride, center_x, center_y, yaw_rad);
  if (stats == nullptr) {
    Finish(out, nullptr, nullptr);
    return absl::OkStatus();
  }
  norm_mean_.resize(n);
  norm_std_.resize(n);
  for (int k = 0; k < n; ++k) {
    norm_mean_[k] = stats->mean(k);
    norm_std_[k] = StdOf(*stats, k);
  }
  Finish(out, norm_mean_.data(), norm_std_.data());
  return absl::OkStatus();
}

void ChannelStatsAccumulator::Add(const BevImage& image) {
  const size_t plane = image.plane();
  for (size_t cell = 0; cell < plane; ++cell) {
    if (image.data[cell] == 0.0f) continue;  // log1p(count) is 0 only for empty cells
    ++cells_;
    for (size_t c = 0; c < sum_.size(); ++c) {
      const double v = image.data[c * plane + cell];
      sum_[c] += v;
      sum_sq_[c] += v * v;
    }
  }
}

ChannelStats ChannelStatsAccumulator::Finish() const {
  ChannelStats stats;
  stats.set_cells(cells_);
  for (size_t c = 0; c < sum_.size(); ++c) {
    const double mean = cells_ > 0 ? sum_[c] / cells_ : 0.0;
    const double var = cells_ > 0 ? std::max(0.0, sum_sq_[c] / cells_ - mean * mean) : 0.0;
    stats.add_mean(mean);
    stats.add_std(std::sqrt(var));
  }
  return stats;
}

absl::Status Normalize(const ChannelStats& stats, BevImage* image) {
  if (stats.mean_size() != image->channels || stats.std_size() != image->channels) {
    return absl::InvalidArgumentError(absl::StrCat("ChannelStats has ", stats.mean_size(),
                                                   " channels, the image ", image->channels));
  }
  const size_t plane = image->plane();
  for (size_t cell = 0; cell < plane; ++cell) {
    if (image->data[cell] == 0.0f) continue;
    for (int c = 0; c < image->channels; ++c) {
      float& v = image->data[c * plane + cell];
      v = static_cast<float>((v - stats.mean(c)) / StdOf(stats, c));
    }
  }
  return absl::OkStatus();
}

}  // namespace bevel::bev
