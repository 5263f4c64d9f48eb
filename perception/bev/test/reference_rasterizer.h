// The BEV rasterizer as it was before its fast paths (issue "Fast where users wait"): every
// cell index by the SPEC's division, a log1p per value. Kept as the tests' oracle for
// byte-identical output and as bev_benchmark's baseline.
#ifndef BEVEL_PERCEPTION_BEV_TEST_REFERENCE_RASTERIZER_H_
#define BEVEL_PERCEPTION_BEV_TEST_REFERENCE_RASTERIZER_H_

#include <cstddef>
#include <cstdint>
#include <vector>

#include "perception/bev/bev.pb.h"
#include "perception/bev/bev_rasterizer.h"

namespace bevel::bev {

class ReferenceBevRasterizer {
 public:
  explicit ReferenceBevRasterizer(const BevConfig& config);  // `config` must be resolved
  void Rasterize(const float* points, size_t count, size_t stride, BevImage* out);
  void RasterizeCrop(const float* points, size_t count, size_t stride, double center_x,
                     double center_y, double yaw_rad, BevImage* out);

 private:
  struct Cell {
    uint32_t count;
    float max_z, min_z;
    double sum_z, sum_intensity;
  };
  void Begin();
  void Add(double u, double v, float z, float intensity);
  void Finish(BevImage* out);

  BevConfig config_;
  int size_ = 0, bins_ = 0;
  double half_extent_ = 0, inv_cell_ = 0;
  std::vector<int32_t> slot_of_cell_;
  std::vector<int32_t> touched_;
  std::vector<Cell> cells_;
  std::vector<uint32_t> bin_counts_;
};

}  // namespace bevel::bev

#endif  // BEVEL_PERCEPTION_BEV_TEST_REFERENCE_RASTERIZER_H_
