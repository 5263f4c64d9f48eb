// GoogleTest matchers for absl::Status and absl::StatusOr (Debian's Abseil has none).
//
//   EXPECT_OK(LoadConfig(path, &config));
//   ASSERT_OK_AND_ASSIGN(Table table, LoadTable(path));
//   EXPECT_THAT(LoadTable("nope.json"), StatusIs(absl::StatusCode::kNotFound, HasSubstr("nope")));
//   EXPECT_THAT(Parse("1"), IsOkAndHolds(1));
#ifndef BEVEL_BASE_STATUS_MATCHERS_H_
#define BEVEL_BASE_STATUS_MATCHERS_H_

#include <ostream>
#include <type_traits>
#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "base/status_macros.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel::testing {

inline const absl::Status& GetStatus(const absl::Status& status) { return status; }
template <typename T>
const absl::Status& GetStatus(const absl::StatusOr<T>& status_or) {
  return status_or.status();
}

// Matches a Status or StatusOr whose code is `code` and whose message matches `message`.
MATCHER_P2(StatusIs, code, message_matcher,
           std::string("status code ") + absl::StatusCodeToString(code)) {
  const absl::Status& status = GetStatus(arg);
  *result_listener << "whose status is " << status;
  return status.code() == code &&
         ::testing::ExplainMatchResult(message_matcher, std::string(status.message()),
                                       result_listener);
}

MATCHER(IsOk, "is OK") {
  const absl::Status& status = GetStatus(arg);
  *result_listener << "whose status is " << status;
  return status.ok();
}

// Matches an OK StatusOr whose value matches `value_matcher`.
MATCHER_P(IsOkAndHolds, value_matcher, "is OK and holds a matching value") {
  if (!arg.ok()) {
    *result_listener << "whose status is " << arg.status();
    return false;
  }
  return ::testing::ExplainMatchResult(value_matcher, *arg, result_listener);
}

}  // namespace bevel::testing

#define EXPECT_OK(expr) EXPECT_THAT((expr), ::bevel::testing::IsOk())
#define ASSERT_OK(expr) ASSERT_THAT((expr), ::bevel::testing::IsOk())

#define ASSERT_OK_AND_ASSIGN(lhs, expr) \
  ASSERT_OK_AND_ASSIGN_IMPL_(BEVEL_STATUS_CONCAT_(bevel_statusor_, __LINE__), lhs, expr)
#define ASSERT_OK_AND_ASSIGN_IMPL_(statusor, lhs, expr) \
  auto statusor = (expr);                               \
  ASSERT_TRUE(statusor.ok()) << statusor.status();      \
  lhs = std::move(statusor).value()

#endif  // BEVEL_BASE_STATUS_MATCHERS_H_
