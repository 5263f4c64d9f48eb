#include "base/status_macros.h"

#include "base/status_matchers.h"
#include "gtest/gtest.h"

namespace bevel {
namespace {

using ::bevel::testing::IsOkAndHolds;
using ::bevel::testing::StatusIs;
using ::testing::HasSubstr;

absl::StatusOr<int> Half(int x) {
  if (x % 2 != 0) return absl::InvalidArgumentError("odd");
  return x / 2;
}

absl::StatusOr<int> Quarter(int x) {
  BEVEL_ASSIGN_OR_RETURN(int half, Half(x));
  BEVEL_ASSIGN_OR_RETURN(int quarter, Half(half));
  return quarter;
}

int calls = 0;
absl::Status CountAndFail(bool fail) {
  ++calls;
  return fail ? absl::NotFoundError("gone") : absl::OkStatus();
}

absl::Status TwoSteps(bool fail_first) {
  BEVEL_RETURN_IF_ERROR(CountAndFail(fail_first));
  BEVEL_RETURN_IF_ERROR(CountAndFail(false));
  return absl::OkStatus();
}

TEST(StatusMacrosTest, AssignOrReturnPropagatesValueAndError) {
  EXPECT_THAT(Quarter(8), IsOkAndHolds(2));
  EXPECT_THAT(Quarter(6), StatusIs(absl::StatusCode::kInvalidArgument, "odd"));
  EXPECT_THAT(Quarter(3), StatusIs(absl::StatusCode::kInvalidArgument, "odd"));
}

TEST(StatusMacrosTest, ReturnIfErrorStopsAtFirstError) {
  calls = 0;
  EXPECT_THAT(TwoSteps(true), StatusIs(absl::StatusCode::kNotFound, "gone"));
  EXPECT_EQ(calls, 1);
  calls = 0;
  EXPECT_OK(TwoSteps(false));
  EXPECT_EQ(calls, 2);
}

TEST(StatusMacrosTest, AnnotateKeepsCodeAndPrependsContext) {
  absl::Status annotated = Annotate(absl::DataLossError("truncated"), "a.bin");
  EXPECT_THAT(annotated, StatusIs(absl::StatusCode::kDataLoss, "a.bin: truncated"));
  EXPECT_OK(Annotate(absl::OkStatus(), "ignored"));
}

TEST(StatusMatchersTest, MatchersRejectWrongCodeAndMessage) {
  absl::Status status = absl::NotFoundError("table sample.json missing");
  EXPECT_THAT(status, ::testing::Not(StatusIs(absl::StatusCode::kInternal, HasSubstr("sample"))));
  EXPECT_THAT(status, ::testing::Not(StatusIs(absl::StatusCode::kNotFound, HasSubstr("scene"))));
  EXPECT_THAT(Half(3), ::testing::Not(IsOkAndHolds(1)));
  EXPECT_THAT(Half(4), ::testing::Not(IsOkAndHolds(3)));
}

}  // namespace
}  // namespace bevel
