#include "datasets/nuscenes/token_index.h"

#include <map>
#include <random>
#include <vector>

#include "base/status_matchers.h"
#include "gtest/gtest.h"

namespace bevel::nuscenes {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::AllOf;
using ::testing::HasSubstr;

struct Record {
  Token token;
};

std::vector<Record> RandomRecords(size_t n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<Record> records(n);
  for (Record& r : records) r.token = Token(rng(), rng());
  return records;
}

TEST(TokenIndexTest, FindsEveryTokenAndNoOther) {
  // Big enough for the parallel build (several blocks of 65,536 per thread).
  const std::vector<Record> records = RandomRecords(300'000, 1);
  for (int threads : {1, 2, 3}) {
    TokenIndex index;
    ASSERT_OK(index.Build("table.json", records, threads));
    EXPECT_EQ(index.size(), records.size());
    for (size_t i = 0; i < records.size(); i += 7) {
      ASSERT_EQ(index.Find(records, records[i].token), static_cast<int32_t>(i)) << threads;
    }
    for (const Record& absent : RandomRecords(10'000, 2)) {
      ASSERT_EQ(index.Find(records, absent.token), TokenIndex::kAbsent);
    }
  }
}

TEST(TokenIndexTest, DecimalHexAndNullTokensAreDistinct) {
  std::vector<Record> records(4);
  records[0].token = Token::FromStringOrDie("1");
  records[1].token = Token::FromStringOrDie("01");  // prints back differently: its own token
  records[2].token = Token::FromStringOrDie("00000000000000000000000000000001");
  records[3].token = Token();
  TokenIndex index;
  ASSERT_OK(index.Build("visibility.json", records, 2));
  for (int32_t i = 0; i < 4; ++i) EXPECT_EQ(index.Find(records, records[i].token), i);
  EXPECT_EQ(index.Find(records, Token::FromStringOrDie("2")), TokenIndex::kAbsent);
}

TEST(TokenIndexTest, EmptyTableFindsNothing) {
  const std::vector<Record> records;
  TokenIndex index;
  EXPECT_EQ(index.Find(records, Token(1, 2)), TokenIndex::kAbsent);
  ASSERT_OK(index.Build("empty.json", records, 2));
  EXPECT_EQ(index.Find(records, Token(1, 2)), TokenIndex::kAbsent);
}

TEST(TokenIndexTest, RepeatNamesTheFirstRepeatInFileOrder) {
  // Two repeats: record 250,000 repeats record 3 (found first by the second thread) and
  // record 200,000 repeats record 100. A file-order reader meets 200,000 first.
  std::vector<Record> records = RandomRecords(300'000, 3);
  records[250'000].token = records[3].token;
  records[200'000].token = records[100].token;
  for (int threads : {1, 2}) {
    TokenIndex index;
    EXPECT_THAT(index.Build("sample_data.json", records, threads),
                StatusIs(absl::StatusCode::kInvalidArgument,
                         AllOf(HasSubstr("sample_data.json: record 200000 (token " +
                                         records[100].token.ToString()),
                               HasSubstr("repeats record 100"))))
        << threads;
  }
}

TEST(TokenIndexTest, RebuildReplacesTheOldIndex) {
  const std::vector<Record> first = RandomRecords(1000, 4), second = RandomRecords(10, 5);
  TokenIndex index;
  ASSERT_OK(index.Build("a.json", first, 2));
  ASSERT_OK(index.Build("b.json", second, 2));
  EXPECT_EQ(index.size(), 10u);
  EXPECT_EQ(index.Find(second, second[9].token), 9);
}

}  // namespace
}  // namespace bevel::nuscenes
