// Small line charts with cairo (real fonts through fontconfig), for report figures: panels of
// series with axes, ticks, a legend and titles, written as a PNG atomically.
//
//   Figure fig(1200, 500, 2, 1);              // 2 panels side by side
//   Panel& p = fig.panel(0);
//   p.title = "loss"; p.x_label = "epoch";
//   p.series.push_back({"train", xs, ys});
//   BEVEL_RETURN_IF_ERROR(fig.WritePng("loss.png"));
#ifndef BEVEL_BASE_PLOT_H_
#define BEVEL_BASE_PLOT_H_

#include <cmath>
#include <string>
#include <vector>

#include "absl/status/status.h"

namespace bevel {

struct Series {
  std::string name;
  std::vector<double> x, y;
  // Empty: the palette's next colour. Otherwise "#rrggbb".
  std::string color;
  bool dashed = false;
  bool markers = false;
};

struct Panel {
  std::string title, x_label, y_label;
  std::vector<Series> series;
  // Axis ranges; NaN: from the data.
  double x_min = std::nan(""), x_max = std::nan(""), y_min = std::nan(""), y_max = std::nan("");
};

class Figure {
 public:
  Figure(int width_px, int height_px, int columns, int rows);
  Panel& panel(int i) { return panels_[i]; }
  int panels() const { return static_cast<int>(panels_.size()); }
  std::string title;
  absl::Status WritePng(const std::string& path) const;

 private:
  int width_, height_, columns_, rows_;
  std::vector<Panel> panels_;
};

}  // namespace bevel

#endif  // BEVEL_BASE_PLOT_H_
