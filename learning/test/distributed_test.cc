// torchrun's environment read as the trainer reads it, and the errors that name a bad value.
#include "learning/distributed.h"

#include <cstdlib>

#include "base/status_matchers.h"
#include "gtest/gtest.h"

namespace bevel::learning {
namespace {

using ::bevel::testing::StatusIs;
using ::testing::HasSubstr;

class DistributedEnvTest : public ::testing::Test {
 protected:
  void SetUp() override {
    for (const char* v : {"RANK", "WORLD_SIZE", "LOCAL_RANK", "LOCAL_WORLD_SIZE", "MASTER_ADDR",
                          "MASTER_PORT", "BEVEL_COLLECTIVE_TIMEOUT_S"}) {
      unsetenv(v);
    }
  }
};

TEST_F(DistributedEnvTest, NothingSetIsOneProcess) {
  ASSERT_OK_AND_ASSIGN(const DistributedEnv env, DistributedEnvFromEnvironment());
  EXPECT_EQ(env.world_size, 1);
  EXPECT_EQ(env.rank, 0);
  EXPECT_FALSE(env.enabled());
  EXPECT_TRUE(env.is_main());
}

TEST_F(DistributedEnvTest, ReadsTorchrunsVariables) {
  setenv("RANK", "3", 1);
  setenv("WORLD_SIZE", "8", 1);
  setenv("LOCAL_RANK", "1", 1);
  setenv("LOCAL_WORLD_SIZE", "2", 1);
  setenv("MASTER_ADDR", "node-0", 1);
  setenv("MASTER_PORT", "29411", 1);
  setenv("BEVEL_COLLECTIVE_TIMEOUT_S", "12.5", 1);
  ASSERT_OK_AND_ASSIGN(const DistributedEnv env, DistributedEnvFromEnvironment());
  EXPECT_EQ(env.rank, 3);
  EXPECT_EQ(env.world_size, 8);
  EXPECT_EQ(env.local_rank, 1);
  EXPECT_EQ(env.local_world_size, 2);
  EXPECT_EQ(env.master_addr, "node-0");
  EXPECT_EQ(env.master_port, 29411);
  EXPECT_EQ(env.timeout_s, 12.5);
  EXPECT_TRUE(env.enabled());
  EXPECT_FALSE(env.is_main());
}

TEST_F(DistributedEnvTest, WithoutLocalWorldSizeEveryProcessIsLocal) {
  setenv("WORLD_SIZE", "2", 1);
  ASSERT_OK_AND_ASSIGN(const DistributedEnv env, DistributedEnvFromEnvironment());
  EXPECT_EQ(env.local_world_size, 2);
}

TEST_F(DistributedEnvTest, BadValuesNameTheVariable) {
  setenv("WORLD_SIZE", "two", 1);
  EXPECT_THAT(DistributedEnvFromEnvironment().status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("WORLD_SIZE='two'")));
  setenv("WORLD_SIZE", "2", 1);
  setenv("RANK", "2", 1);
  EXPECT_THAT(DistributedEnvFromEnvironment().status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("RANK=2 is not in [0, ")));
  setenv("RANK", "1", 1);
  setenv("MASTER_PORT", "70000", 1);
  EXPECT_THAT(DistributedEnvFromEnvironment().status(),
              StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("MASTER_PORT=70000")));
  setenv("MASTER_PORT", "29500", 1);
  setenv("BEVEL_COLLECTIVE_TIMEOUT_S", "-1", 1);
  EXPECT_THAT(
      DistributedEnvFromEnvironment().status(),
      StatusIs(absl::StatusCode::kInvalidArgument, HasSubstr("BEVEL_COLLECTIVE_TIMEOUT_S")));
}

}  // namespace
}  // namespace bevel::learning
