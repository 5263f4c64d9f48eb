// Test-only: a scratch directory per test, under Bazel's TEST_TMPDIR, named after the running
// test so that the tests of one binary never share files.
#ifndef BEVEL_BASE_TEST_DIR_H_
#define BEVEL_BASE_TEST_DIR_H_

#include <cstdlib>
#include <string>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"

namespace bevel {

// TEST_TMPDIR/<test name>; not created.
inline std::string TestDir() {
  const char* tmp = std::getenv("TEST_TMPDIR");
  return absl::StrCat(tmp == nullptr ? "/tmp" : tmp, "/",
                      ::testing::UnitTest::GetInstance()->current_test_info()->name());
}

}  // namespace bevel

#endif  // BEVEL_BASE_TEST_DIR_H_
