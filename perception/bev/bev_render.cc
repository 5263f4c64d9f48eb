#include "perception/bev/bev_render.h"

#include <cairo/cairo.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/font_caches.h"

namespace bevel::bev {
namespace {

// Viridis at 9 stops: readable in grey and for colour-blind readers.
constexpr std::array<std::array<double, 3>, 9> kViridis = {{{0.267, 0.005, 0.329},
                                                            {0.278, 0.175, 0.483},
                                                            {0.229, 0.322, 0.546},
                                                            {0.173, 0.449, 0.558},
                                                            {0.128, 0.567, 0.551},
                                                            {0.153, 0.680, 0.504},
                                                            {0.369, 0.789, 0.383},
                                                            {0.678, 0.864, 0.190},
                                                            {0.993, 0.906, 0.144}}};

std::array<double, 3> Viridis(double t) {
  t = std::clamp(t, 0.0, 1.0) * (kViridis.size() - 1);
  const int i = std::min(static_cast<int>(t), static_cast<int>(kViridis.size()) - 2);
  const double u = t - i;
  std::array<double, 3> out;
  for (int c = 0; c < 3; ++c) out[c] = (1 - u) * kViridis[i][c] + u * kViridis[i + 1][c];
  return out;
}

}  // namespace

std::string ChannelName(const BevConfig& config, int channel) {
  static const char* kBase[kBaseChannels] = {
      "log1p(count)", "mean z", "max z", "min z", "max z - min z", "mean intensity / 255"};
  if (channel < kBaseChannels) return kBase[channel];
  const int b = channel - kBaseChannels;
  const double lo = config.bin_min_z_m() + b * config.bin_size_m();
  return absl::StrFormat("log1p(count), height bin %d [%.2f, %.2f) m", b, lo,
                         lo + config.bin_size_m());
}

absl::Status WriteChannelPng(const BevImage& image, int channel, double extent_m,
                             double cell_size_m, int pixels_per_cell,
                             const std::vector<DrawnBox>& boxes, const std::string& caption,
                             const std::string& path) {
  if (channel < 0 || channel >= image.channels) {
    return absl::InvalidArgumentError(
        absl::StrCat("channel ", channel, " is not in 0..", image.channels - 1));
  }
  const int ppc = std::max(1, pixels_per_cell);
  const int caption_px = 22;
  const int w = image.cols * ppc, h = image.rows * ppc + caption_px;
  ReleaseFontCachesAtExit();
  cairo_surface_t* surface = cairo_image_surface_create(CAIRO_FORMAT_RGB24, w, h);
  // Colour range over occupied cells.
  const size_t plane = image.plane();
  float lo = 1e30f, hi = -1e30f;
  for (size_t i = 0; i < plane; ++i) {
    if (image.data[i] == 0.0f) continue;
    lo = std::min(lo, image.data[channel * plane + i]);
    hi = std::max(hi, image.data[channel * plane + i]);
  }
  if (!(hi > lo)) hi = lo + 1;
  unsigned char* px = cairo_image_surface_get_data(surface);
  const int stride = cairo_image_surface_get_stride(surface);
  cairo_surface_flush(surface);
  for (int r = 0; r < image.rows; ++r) {
    for (int c = 0; c < image.cols; ++c) {
      const size_t cell = static_cast<size_t>(r) * image.cols + c;
      std::array<double, 3> rgb = {0.08, 0.08, 0.10};  // empty
      if (image.data[cell] != 0.0f)
        rgb = Viridis((image.data[channel * plane + cell] - lo) / (hi - lo));
      for (int dy = 0; dy < ppc; ++dy) {
        uint32_t* row = reinterpret_cast<uint32_t*>(px + (r * ppc + dy) * stride);
        for (int dx = 0; dx < ppc; ++dx) {
          row[c * ppc + dx] = (static_cast<uint32_t>(rgb[0] * 255) << 16) |
                              (static_cast<uint32_t>(rgb[1] * 255) << 8) |
                              static_cast<uint32_t>(rgb[2] * 255);
        }
      }
    }
  }
  cairo_surface_mark_dirty(surface);
  cairo_t* cr = cairo_create(surface);
  // Metric (x forward, y left) to pixels: column from y, row from x.
  const double scale = ppc / cell_size_m, half = 0.5 * extent_m;
  auto to_px = [&](double x, double y, double* u, double* v) {
    *u = (half - y) * scale;
    *v = (half - x) * scale;
  };
  cairo_set_line_width(cr, std::max(1.0, 0.6 * ppc));
  for (const DrawnBox& b : boxes) {
    const double c = std::cos(b.yaw_rad), s = std::sin(b.yaw_rad);
    const double corners[4][2] = {{0.5 * b.length_m, 0.5 * b.width_m},
                                  {0.5 * b.length_m, -0.5 * b.width_m},
                                  {-0.5 * b.length_m, -0.5 * b.width_m},
                                  {-0.5 * b.length_m, 0.5 * b.width_m}};
    cairo_set_source_rgb(cr, b.r, b.g, b.b);
    for (int k = 0; k < 4; ++k) {
      double u, v;
      to_px(b.x_m + c * corners[k][0] - s * corners[k][1],
            b.y_m + s * corners[k][0] + c * corners[k][1], &u, &v);
      k == 0 ? cairo_move_to(cr, u, v) : cairo_line_to(cr, u, v);
    }
    cairo_close_path(cr);
    cairo_stroke(cr);
    double u0, v0, u1, v1;  // heading tick
    to_px(b.x_m, b.y_m, &u0, &v0);
    to_px(b.x_m + c * 0.5 * b.length_m, b.y_m + s * 0.5 * b.length_m, &u1, &v1);
    cairo_move_to(cr, u0, v0);
    cairo_line_to(cr, u1, v1);
    cairo_stroke(cr);
  }
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_rectangle(cr, 0, h - caption_px, w, caption_px);
  cairo_fill(cr);
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_select_font_face(cr, "DejaVu Sans", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, 12);
  cairo_move_to(cr, 4, h - 6);
  cairo_show_text(cr, absl::StrFormat("%s  [%.3g, %.3g]", caption, lo, hi).c_str());
  cairo_destroy(cr);
  const std::string tmp = path + ".tmp";
  const cairo_status_t status = cairo_surface_write_to_png(surface, tmp.c_str());
  cairo_surface_destroy(surface);
  if (status != CAIRO_STATUS_SUCCESS) {
    return absl::InternalError(
        absl::StrCat(path, ": cannot write PNG: ", cairo_status_to_string(status)));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    return absl::InternalError(absl::StrCat(path, ": cannot rename the written PNG into place"));
  }
  return absl::OkStatus();
}

}  // namespace bevel::bev
