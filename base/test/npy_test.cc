#include "base/npy.h"

#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/status_matchers.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel {
namespace {

TEST(NpyTest, HeaderIsNumpysVersion1) {
  const std::vector<float> data = {1, 2, 3, 4, 5, 6};
  const std::string bytes = NpyFloat32(data, {2, 3});
  ASSERT_GE(bytes.size(), 10u);
  EXPECT_EQ(bytes.substr(0, 8), std::string("\x93NUMPY\x01\x00", 8));
  const size_t header_len =
      static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
  EXPECT_EQ((10 + header_len) % 64, 0u);  // numpy aligns the data to 64 bytes
  const std::string header = bytes.substr(10, header_len);
  EXPECT_EQ(header.rfind("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }", 0), 0u);
  EXPECT_EQ(header.back(), '\n');
  EXPECT_EQ(bytes.size(), 10 + header_len + 6 * sizeof(float));
  // Values in C order, little-endian float32: 1.0f is 00 00 80 3f.
  EXPECT_EQ(bytes.substr(10 + header_len, 4), std::string("\x00\x00\x80\x3f", 4));
  EXPECT_NE(NpyFloat32(data, {6}).find("'shape': (6,), }"), std::string::npos);
}

TEST(NpyTest, RoundTripAndErrors) {
  const std::string dir = std::getenv("TEST_TMPDIR");
  const std::vector<float> data = {0.5f, -1.25f, 3e8f, 7.f};
  ASSERT_OK(WriteNpyFloat32(dir + "/a.npy", data, {1, 4}));
  ASSERT_OK_AND_ASSIGN(NpyArray back, ReadNpyFloat32(dir + "/a.npy"));
  EXPECT_EQ(back.shape, (std::vector<int64_t>{1, 4}));
  EXPECT_EQ(back.data, data);
  EXPECT_THAT(WriteNpyFloat32(dir + "/b.npy", data, {3, 2}),
              testing::StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("b.npy")));
  ASSERT_OK_AND_ASSIGN(std::string bytes, ReadFileToString(dir + "/a.npy"));
  ASSERT_OK(WriteFileAtomically(dir + "/cut.npy", bytes.substr(0, bytes.size() - 2)));
  EXPECT_THAT(ReadNpyFloat32(dir + "/cut.npy"),
              testing::StatusIs(absl::StatusCode::kDataLoss, ::testing::HasSubstr("cut.npy")));
}

}  // namespace
}  // namespace bevel
