// The synthetic camera-detector box noise of SPEC.md section 7: depth and lateral errors along
// and across each frame's line of sight, height, size and yaw errors, with outliers and flips.
// Draws are a function of (config seed, window id) only.
//
//   BoxNoise noise(config);
//   Track noisy = noise.Apply(ground_truth, window.id());
#ifndef BEVEL_ESTIMATION_BOX_NOISE_H_
#define BEVEL_ESTIMATION_BOX_NOISE_H_

#include <cstdint>
#include <random>

#include "absl/status/status.h"
#include "estimation/estimation.pb.h"
#include "estimation/track.h"

namespace bevel::estimation {

// Fills defaults explicitly and checks ranges; errors name the field.
absl::Status ResolveNoiseConfig(NoiseConfig* config);

// Portable draws from a fully specified engine (the standard's distributions are not).
class NoiseRng {
 public:
  explicit NoiseRng(uint64_t seed) : engine_(seed) {}
  double Uniform();  // [0, 1)
  double Normal(double mean, double std);
  double Laplace(double location, double scale);

 private:
  std::mt19937_64 engine_;
};

class BoxNoise {
 public:
  explicit BoxNoise(const NoiseConfig& config) : config_(config) {}  // resolved
  Track Apply(const Track& truth, int64_t window_id) const;
  // One frame's box, drawn with `rng` (for tests of the marginals).
  BoxState Perturb(const BoxState& box, const Eigen::Vector2d& ego_xy, NoiseRng& rng) const;

 private:
  struct Offsets {
    double depth, lateral, height;
  };
  Offsets DrawOffsets(double d, NoiseRng& rng) const;
  // `growth` scales the yaw error (the offsets come grown).
  BoxState PerturbWith(const BoxState& box, const Eigen::Vector2d& ego_xy, const Offsets& o,
                       double growth, NoiseRng& rng) const;
  NoiseConfig config_;
};

}  // namespace bevel::estimation

#endif  // BEVEL_ESTIMATION_BOX_NOISE_H_
