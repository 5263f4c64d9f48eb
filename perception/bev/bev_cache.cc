#include "perception/bev/bev_cache.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "Eigen/Core"
#include "absl/strings/str_cat.h"
#include "base/fnv.h"

namespace bevel::bev {
namespace {

constexpr char kMagic[4] = {'B', 'E', 'V', 'C'};
constexpr uint32_t kVersion = kSparseHalfVersion;
// Magic, five uint32 fields, the checksum.
constexpr size_t kChecksumAt = 4 + 5 * sizeof(uint32_t);
constexpr size_t kHeader = kChecksumAt + sizeof(uint64_t);
constexpr float kHalfMax = 65504.0f;

template <typename T>
void Put(std::string* out, const T& value) {
  out->append(reinterpret_cast<const char*>(&value), sizeof(T));
}

// A cell is occupied when any channel is non-zero.
bool Occupied(const float* data, size_t plane, int channels, size_t cell) {
  for (int c = 0; c < channels; ++c) {
    if (data[c * plane + cell] != 0.0f) return true;
  }
  return false;
}

// The half a cache holds for `v`: rounded, and saturated where half's range ends.
Eigen::half ToHalf(float v) {
  return Eigen::half(std::isnan(v) ? v : std::clamp(v, -kHalfMax, kHalfMax));
}

// FNV-1a of the file without its checksum field.
uint64_t Checksum(const std::string& bytes) {
  Fnv1a64 h;
  h.Mix(bytes.data(), kChecksumAt);
  h.Mix(bytes.data() + kHeader, bytes.size() - kHeader);
  return h.value();
}

}  // namespace

std::string EncodeSparseHalf(const BevImage& image) {
  const size_t plane = image.plane();
  std::vector<uint32_t> cells;
  for (size_t i = 0; i < plane; ++i) {
    if (Occupied(image.data.data(), plane, image.channels, i)) {
      cells.push_back(static_cast<uint32_t>(i));
    }
  }
  std::string out(kMagic, 4);
  Put(&out, kVersion);
  Put(&out, static_cast<uint32_t>(image.channels));
  Put(&out, static_cast<uint32_t>(image.rows));
  Put(&out, static_cast<uint32_t>(image.cols));
  Put(&out, static_cast<uint32_t>(cells.size()));
  Put(&out, uint64_t{0});  // the checksum, filled in last
  out.append(reinterpret_cast<const char*>(cells.data()), cells.size() * sizeof(uint32_t));
  const size_t values_at = out.size();
  out.resize(values_at + cells.size() * image.channels * sizeof(uint16_t));
  uint16_t* values = reinterpret_cast<uint16_t*>(&out[values_at]);
  for (size_t k = 0; k < cells.size(); ++k) {
    for (int c = 0; c < image.channels; ++c) {
      const Eigen::half h = ToHalf(image.data[c * plane + cells[k]]);
      std::memcpy(&values[k * image.channels + c], &h, sizeof(uint16_t));
    }
  }
  const uint64_t checksum = Checksum(out);
  std::memcpy(&out[kChecksumAt], &checksum, sizeof(checksum));
  return out;
}

absl::Status DecodeSparseHalf(const std::string& bytes, const std::string& source, BevImage* out) {
  if (bytes.size() < kHeader || std::memcmp(bytes.data(), kMagic, 4) != 0) {
    return absl::DataLossError(absl::StrCat(source, ": not a BEV cache file (bad header)"));
  }
  uint32_t header[5];
  std::memcpy(header, bytes.data() + 4, sizeof(header));
  const auto [version, channels, rows, cols, occupied] =
      std::tuple{header[0], header[1], header[2], header[3], header[4]};
  if (version != kVersion) {
    return absl::DataLossError(
        absl::StrCat(source, ": BEV cache version ", version, ", this build reads ", kVersion));
  }
  const uint64_t plane = static_cast<uint64_t>(rows) * cols;
  const uint64_t expected = kHeader + occupied * (sizeof(uint32_t) + channels * sizeof(uint16_t));
  if (channels == 0 || channels > 1024 || plane == 0 || plane > (1u << 28) || occupied > plane ||
      bytes.size() != expected) {
    return absl::DataLossError(absl::StrCat(source, ": BEV cache of ", bytes.size(),
                                            " bytes does not match its header (", channels, " x ",
                                            rows, " x ", cols, ", ", occupied, " cells)"));
  }
  uint64_t stored;
  std::memcpy(&stored, bytes.data() + kChecksumAt, sizeof(stored));
  if (stored != Checksum(bytes)) {
    return absl::DataLossError(absl::StrCat(
        source,
        ": BEV cache checksum does not match its bytes (the file is corrupt; delete it "
        "and it is built again)"));
  }
  out->channels = static_cast<int>(channels);
  out->rows = static_cast<int>(rows);
  out->cols = static_cast<int>(cols);
  out->data.assign(channels * plane, 0.0f);
  const char* cells_at = bytes.data() + kHeader;
  const char* values_at = cells_at + occupied * sizeof(uint32_t);
  for (uint32_t k = 0; k < occupied; ++k) {
    uint32_t cell;
    std::memcpy(&cell, cells_at + k * sizeof(uint32_t), sizeof(cell));
    if (cell >= plane) {
      return absl::DataLossError(
          absl::StrCat(source, ": cell index ", cell, " of record ", k, " is outside the grid"));
    }
    for (uint32_t c = 0; c < channels; ++c) {
      Eigen::half h;
      std::memcpy(&h, values_at + (static_cast<size_t>(k) * channels + c) * sizeof(uint16_t),
                  sizeof(uint16_t));
      const float v = static_cast<float>(h);
      if (!std::isfinite(v)) {
        return absl::DataLossError(absl::StrCat(source, ": channel ", c, " of record ", k,
                                                " (cell ", cell, ") is not finite"));
      }
      out->data[c * plane + cell] = v;
    }
  }
  return absl::OkStatus();
}

void RoundTripSparseHalf(BevImage* image) {
  const size_t plane = image->plane();
  float* data = image->data.data();
  for (size_t i = 0; i < plane; ++i) {
    const bool occupied = Occupied(data, plane, image->channels, i);
    for (int c = 0; c < image->channels; ++c) {
      float& v = data[c * plane + i];
      v = occupied ? static_cast<float>(ToHalf(v)) : 0.0f;
    }
  }
}

}  // namespace bevel::bev
