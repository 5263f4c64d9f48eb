#include "base/plot.h"

#include "cairo/cairo.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "base/file.h"
#include "base/font_caches.h"

namespace bevel {
namespace {

struct Rgb {
  double r, g, b;
};

// Tableau-like palette, readable on white.
const Rgb kPalette[] = {{0.12, 0.47, 0.71}, {1.00, 0.50, 0.05}, {0.17, 0.63, 0.17},
                        {0.84, 0.15, 0.16}, {0.58, 0.40, 0.74}, {0.55, 0.34, 0.29},
                        {0.89, 0.47, 0.76}, {0.50, 0.50, 0.50}};

Rgb ParseColor(const std::string& hex, int index) {
  unsigned r, g, b;
  if (hex.size() == 7 && std::sscanf(hex.c_str(), "#%02x%02x%02x", &r, &g, &b) == 3) {
    return {r / 255.0, g / 255.0, b / 255.0};
  }
  return kPalette[index % 8];
}

// Round tick step giving about `target` ticks.
double TickStep(double span, int target) {
  const double raw = span / std::max(1, target);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 2.5, 5.0, 10.0}) {
    if (raw <= m * mag) return m * mag;
  }
  return 10 * mag;
}

void Text(cairo_t* cr, double x, double y, const std::string& s, double size, double align_x,
          double align_y, bool bold = false, bool vertical = false) {
  cairo_select_font_face(cr, "DejaVu Sans", CAIRO_FONT_SLANT_NORMAL,
                         bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, size);
  cairo_text_extents_t e;
  cairo_text_extents(cr, s.c_str(), &e);
  cairo_save(cr);
  cairo_translate(cr, x, y);
  if (vertical) cairo_rotate(cr, -M_PI / 2);
  cairo_move_to(cr, -e.x_bearing - align_x * e.width, -e.y_bearing - align_y * e.height);
  cairo_show_text(cr, s.c_str());
  cairo_restore(cr);
}

std::string TickLabel(double v, double step) {
  if (std::abs(v) < 1e-12 * step) v = 0;
  const int decimals = std::max(0, static_cast<int>(-std::floor(std::log10(step) + 1e-9)));
  return absl::StrFormat("%.*f", decimals, v);
}

// A panel's plot area in pixels and its data ranges, with the map between them.
struct Frame {
  double left, right, top, bottom;
  double xmin, xmax, ymin, ymax;
  double px(double x) const { return left + (x - xmin) / (xmax - xmin) * (right - left); }
  double py(double y) const { return bottom - (y - ymin) / (ymax - ymin) * (bottom - top); }
};

// The panel's ranges: those it sets, else the finite data's (y with 5 % margins).
Frame FrameOf(const Panel& p, double x0, double y0, double w, double h) {
  Frame f;
  f.left = x0 + 70, f.right = x0 + w - 20, f.top = y0 + 40, f.bottom = y0 + h - 55;
  double xmin = p.x_min, xmax = p.x_max, ymin = p.y_min, ymax = p.y_max;
  double dxmin = INFINITY, dxmax = -INFINITY, dymin = INFINITY, dymax = -INFINITY;
  for (const Series& s : p.series) {
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      dxmin = std::min(dxmin, s.x[i]);
      dxmax = std::max(dxmax, s.x[i]);
      dymin = std::min(dymin, s.y[i]);
      dymax = std::max(dymax, s.y[i]);
    }
  }
  if (!std::isfinite(dxmin)) dxmin = 0, dxmax = 1, dymin = 0, dymax = 1;
  if (std::isnan(xmin)) xmin = dxmin;
  if (std::isnan(xmax)) xmax = dxmax;
  if (std::isnan(ymin)) ymin = dymin - 0.05 * (dymax - dymin);
  if (std::isnan(ymax)) ymax = dymax + 0.05 * (dymax - dymin);
  if (xmax <= xmin) xmax = xmin + 1;
  if (ymax <= ymin) ymax = ymin + 1;
  f.xmin = xmin, f.xmax = xmax, f.ymin = ymin, f.ymax = ymax;
  return f;
}

void DrawGrid(cairo_t* cr, const Panel& p, const Frame& f, double x0, double y0) {
  cairo_set_line_width(cr, 1);
  const double xs = TickStep(f.xmax - f.xmin, 6), ys = TickStep(f.ymax - f.ymin, 5);
  for (double t = std::ceil(f.xmin / xs) * xs; t <= f.xmax + 1e-9 * xs; t += xs) {
    cairo_set_source_rgb(cr, 0.9, 0.9, 0.9);
    cairo_move_to(cr, f.px(t), f.top);
    cairo_line_to(cr, f.px(t), f.bottom);
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
    Text(cr, f.px(t), f.bottom + 6, TickLabel(t, xs), 12, 0.5, 0);
  }
  for (double t = std::ceil(f.ymin / ys) * ys; t <= f.ymax + 1e-9 * ys; t += ys) {
    cairo_set_source_rgb(cr, 0.9, 0.9, 0.9);
    cairo_move_to(cr, f.left, f.py(t));
    cairo_line_to(cr, f.right, f.py(t));
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
    Text(cr, f.left - 6, f.py(t), TickLabel(t, ys), 12, 1, 0.5);
  }
  cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
  cairo_rectangle(cr, f.left, f.top, f.right - f.left, f.bottom - f.top);
  cairo_stroke(cr);
  Text(cr, (f.left + f.right) / 2, y0 + 12, p.title, 15, 0.5, 0, /*bold=*/true);
  Text(cr, (f.left + f.right) / 2, f.bottom + 28, p.x_label, 13, 0.5, 0);
  Text(cr, x0 + 14, (f.top + f.bottom) / 2, p.y_label, 13, 0.5, 0, false, /*vertical=*/true);
}

void DrawSeries(cairo_t* cr, const Panel& p, const Frame& f) {
  // Clipped to the plot area.
  cairo_save(cr);
  cairo_rectangle(cr, f.left, f.top, f.right - f.left, f.bottom - f.top);
  cairo_clip(cr);
  int index = 0;
  for (const Series& s : p.series) {
    const Rgb c = ParseColor(s.color, index++);
    cairo_set_source_rgb(cr, c.r, c.g, c.b);
    cairo_set_line_width(cr, 2);
    const double dash[] = {6, 4};
    cairo_set_dash(cr, dash, s.dashed ? 2 : 0, 0);
    bool pen_down = false;
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
        pen_down = false;
        continue;
      }
      if (pen_down) {
        cairo_line_to(cr, f.px(s.x[i]), f.py(s.y[i]));
      } else {
        cairo_move_to(cr, f.px(s.x[i]), f.py(s.y[i]));
      }
      pen_down = true;
    }
    cairo_stroke(cr);
    cairo_set_dash(cr, dash, 0, 0);
    if (s.markers) {
      for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
        if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
        cairo_arc(cr, f.px(s.x[i]), f.py(s.y[i]), 3, 0, 2 * M_PI);
        cairo_fill(cr);
      }
    }
  }
  cairo_restore(cr);
}

// Top right, as wide as its longest name.
void DrawLegend(cairo_t* cr, const Panel& p, const Frame& f) {
  cairo_select_font_face(cr, "DejaVu Sans", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, 12);
  double text_w = 0;
  for (const Series& s : p.series) {
    cairo_text_extents_t e;
    cairo_text_extents(cr, s.name.c_str(), &e);
    text_w = std::max(text_w, e.x_advance);
  }
  const double box_w = 40 + text_w, box_x = f.right - box_w - 5;
  double ly = f.top + 10;
  int index = 0;
  for (const Series& s : p.series) {
    const Rgb c = ParseColor(s.color, index++);
    if (s.name.empty()) continue;
    cairo_set_source_rgba(cr, 1, 1, 1, 0.85);
    cairo_rectangle(cr, box_x, ly - 8, box_w, 18);
    cairo_fill(cr);
    cairo_set_source_rgb(cr, c.r, c.g, c.b);
    cairo_set_line_width(cr, 2);
    const double dash[] = {6, 4};
    cairo_set_dash(cr, dash, s.dashed ? 2 : 0, 0);
    cairo_move_to(cr, box_x + 5, ly);
    cairo_line_to(cr, box_x + 30, ly);
    cairo_stroke(cr);
    cairo_set_dash(cr, dash, 0, 0);
    cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
    Text(cr, box_x + 36, ly, s.name, 12, 0, 0.5);
    ly += 18;
  }
}

void DrawPanel(cairo_t* cr, const Panel& p, double x0, double y0, double w, double h) {
  const Frame f = FrameOf(p, x0, y0, w, h);
  DrawGrid(cr, p, f, x0, y0);
  DrawSeries(cr, p, f);
  DrawLegend(cr, p, f);
}

cairo_status_t AppendToString(void* closure, const unsigned char* data, unsigned int length) {
  static_cast<std::string*>(closure)->append(reinterpret_cast<const char*>(data), length);
  return CAIRO_STATUS_SUCCESS;
}

}  // namespace

Figure::Figure(int width_px, int height_px, int columns, int rows)
    : width_(width_px),
      height_(height_px),
      columns_(columns),
      rows_(rows),
      panels_(static_cast<size_t>(columns * rows)) {}

absl::Status Figure::WritePng(const std::string& path) const {
  ReleaseFontCachesAtExit();
  cairo_surface_t* surface = cairo_image_surface_create(CAIRO_FORMAT_RGB24, width_, height_);
  cairo_t* cr = cairo_create(surface);
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);
  const double title_h = title.empty() ? 0 : 34;
  if (!title.empty()) {
    cairo_set_source_rgb(cr, 0, 0, 0);
    Text(cr, width_ / 2.0, 10, title, 17, 0.5, 0, /*bold=*/true);
  }
  const double pw = static_cast<double>(width_) / columns_;
  const double ph = (height_ - title_h) / rows_;
  for (int i = 0; i < static_cast<int>(panels_.size()); ++i) {
    DrawPanel(cr, panels_[i], (i % columns_) * pw, title_h + (i / columns_) * ph, pw, ph);
  }
  std::string png;
  const cairo_status_t status = cairo_surface_write_to_png_stream(surface, AppendToString, &png);
  cairo_destroy(cr);
  cairo_surface_destroy(surface);
  if (status != CAIRO_STATUS_SUCCESS) {
    return absl::InternalError(
        absl::StrCat(path, ": cairo could not encode the PNG: ", cairo_status_to_string(status)));
  }
  return WriteFileAtomically(path, png);
}

}  // namespace bevel
