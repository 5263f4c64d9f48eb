#include "datasets/nuscenes/splits.h"

#include "absl/container/flat_hash_set.h"
#include "base/status_matchers.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace bevel::nuscenes {
namespace {

using ::bevel::testing::StatusIs;

TEST(SplitsTest, OfficialSplitSizesAndDisjointness) {
  // The devkit's splits.py: 700 train, 150 val, 150 test, 8 + 2 mini scenes.
  absl::flat_hash_set<std::string> all;
  for (auto [name, size] :
       std::vector<std::pair<const char*, int>>{{"train", 700}, {"val", 150}, {"test", 150}}) {
    ASSERT_OK_AND_ASSIGN(std::vector<std::string> scenes, OfficialSplit(name));
    EXPECT_EQ(static_cast<int>(scenes.size()), size) << name;
    for (const std::string& scene : scenes) {
      EXPECT_TRUE(all.insert(scene).second) << scene << " is in two splits";
      EXPECT_EQ(OfficialSplitOf(scene), name);
    }
  }
  ASSERT_OK_AND_ASSIGN(std::vector<std::string> mini_train, OfficialSplit("mini_train"));
  ASSERT_OK_AND_ASSIGN(std::vector<std::string> mini_val, OfficialSplit("mini_val"));
  EXPECT_EQ(mini_train.size(), 8u);
  ASSERT_EQ(mini_val.size(), 2u);
  EXPECT_EQ(mini_val[0], "scene-0103");
  EXPECT_EQ(OfficialSplitOf("scene-0103"), "val");
  EXPECT_EQ(OfficialSplitOf("scene-0061"), "train");
  EXPECT_EQ(OfficialSplitOf("synthetic-tiny-0001"), "");
  EXPECT_THAT(OfficialSplit("trainval"),
              StatusIs(absl::StatusCode::kInvalidArgument, ::testing::HasSubstr("trainval")));
}

}  // namespace
}  // namespace bevel::nuscenes
