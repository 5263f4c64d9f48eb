// numpy's .npy format, version 1.0: little-endian float32 arrays in C order, so that Python
// users read bevel's tensors with a bare np.load.
#ifndef BEVEL_BASE_NPY_H_
#define BEVEL_BASE_NPY_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"

namespace bevel {

// The bytes of an .npy file holding `data` with `shape` (product must equal data.size()).
std::string NpyFloat32(absl::Span<const float> data, const std::vector<int64_t>& shape);

// Writes it atomically.
absl::Status WriteNpyFloat32(const std::string& path, absl::Span<const float> data,
                             const std::vector<int64_t>& shape);

struct NpyArray {
  std::vector<int64_t> shape;
  std::vector<float> data;
};
// Reads a version 1.0 '<f4' C-order file (what WriteNpyFloat32 writes); errors name the file.
absl::StatusOr<NpyArray> ReadNpyFloat32(const std::string& path);

}  // namespace bevel

#endif  // BEVEL_BASE_NPY_H_
