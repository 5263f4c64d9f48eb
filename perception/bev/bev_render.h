// Pictures of BEV tensors with cairo: one channel through a perceptually ordered colour map
// (empty cells dark), boxes drawn as oriented rectangles with a heading tick, and a caption.
#ifndef BEVEL_PERCEPTION_BEV_BEV_RENDER_H_
#define BEVEL_PERCEPTION_BEV_BEV_RENDER_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "perception/bev/bev_rasterizer.h"

namespace bevel::bev {

// A box to draw, in the grid's metric frame (the BEV's ego frame, or a crop's box frame).
struct DrawnBox {
  double x_m = 0, y_m = 0, length_m = 0, width_m = 0, yaw_rad = 0;
  double r = 0, g = 1, b = 0;  // colour
};

// Channel names in SPEC.md order, e.g. "max z" or "height bin 3 [-0.25, 0.00) m".
std::string ChannelName(const BevConfig& config, int channel);

// Writes a PNG of `channel` of `image`, `pixels_per_cell` pixels a cell, with `boxes` and a
// caption, atomically. `extent_m`/`cell_size_m` give the grid's metric layout.
absl::Status WriteChannelPng(const BevImage& image, int channel, double extent_m,
                             double cell_size_m, int pixels_per_cell,
                             const std::vector<DrawnBox>& boxes, const std::string& caption,
                             const std::string& path);

}  // namespace bevel::bev

#endif  // BEVEL_PERCEPTION_BEV_BEV_RENDER_H_
