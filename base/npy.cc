#include "base/npy.h"

#include <cstring>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "base/file.h"
#include "base/status_macros.h"

namespace bevel {
namespace {
constexpr char kMagic[] = "\x93NUMPY";
}  // namespace

std::string NpyFloat32(absl::Span<const float> data, const std::vector<int64_t>& shape) {
  // numpy writes (4, 3) for two dimensions and (5,) for one.
  const std::string dims =
      shape.size() == 1 ? absl::StrCat(shape[0], ",") : absl::StrJoin(shape, ", ");
  std::string header =
      absl::StrCat("{'descr': '<f4', 'fortran_order': False, 'shape': (", dims, "), }");
  // Magic (6) + version (2) + length (2) + header + '\n', padded to a multiple of 64.
  const size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
  header.push_back('\n');
  std::string out(kMagic, 6);
  out.push_back('\x01');
  out.push_back('\x00');
  out.push_back(static_cast<char>(header.size() & 0xff));
  out.push_back(static_cast<char>(header.size() >> 8));
  out += header;
  // x86 and ARM are little-endian, as '<f4' says.
  out.append(reinterpret_cast<const char*>(data.data()), data.size() * sizeof(float));
  return out;
}

absl::Status WriteNpyFloat32(const std::string& path, absl::Span<const float> data,
                             const std::vector<int64_t>& shape) {
  int64_t count = 1;
  for (int64_t d : shape) count *= d;
  if (count != static_cast<int64_t>(data.size())) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": shape holds ", count, " values but the data has ", data.size()));
  }
  return WriteFileAtomically(path, NpyFloat32(data, shape));
}

absl::StatusOr<NpyArray> ReadNpyFloat32(const std::string& path) {
  BEVEL_ASSIGN_OR_RETURN(std::string bytes, ReadFileToString(path));
  auto bad = [&](const std::string& why) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": not a float32 .npy v1.0: ", why));
  };
  if (bytes.size() < 10 || bytes.compare(0, 6, kMagic, 6) != 0) return bad("no magic");
  if (bytes[6] != 1) return bad("version is not 1.0");
  const size_t header_len =
      static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
  if (bytes.size() < 10 + header_len) return bad("truncated header");
  const absl::string_view header(bytes.data() + 10, header_len);
  if (header.find("'descr': '<f4'") == absl::string_view::npos) return bad("descr is not <f4");
  if (header.find("'fortran_order': False") == absl::string_view::npos) {
    return bad("Fortran order");
  }
  const size_t open = header.find("'shape': (");
  const size_t close = header.find(')', open);
  if (open == absl::string_view::npos || close == absl::string_view::npos) return bad("no shape");
  NpyArray array;
  int64_t count = 1;
  for (absl::string_view d :
       absl::StrSplit(header.substr(open + 10, close - open - 10), ',', absl::SkipWhitespace())) {
    int64_t v;
    if (!absl::SimpleAtoi(absl::StripAsciiWhitespace(d), &v) || v < 0) return bad("bad shape");
    array.shape.push_back(v);
    count *= v;
  }
  const size_t data_bytes = bytes.size() - 10 - header_len;
  if (data_bytes != static_cast<size_t>(count) * sizeof(float)) {
    return absl::DataLossError(absl::StrCat(path, ": shape needs ", count * 4,
                                            " data bytes, file has ", data_bytes, " (truncated?)"));
  }
  array.data.resize(count);
  std::memcpy(array.data.data(), bytes.data() + 10 + header_len, data_bytes);
  return array;
}

}  // namespace bevel
