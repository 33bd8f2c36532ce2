#include "common/base/tokens.h"

#include <set>

#include "gtest/gtest.h"

namespace hanabi {
namespace {

TEST(TokensTest, SameSecretComparesWholeSecretsOnly) {
  EXPECT_TRUE(SameSecret("0123456789abcdef", "0123456789abcdef"));
  EXPECT_FALSE(SameSecret("0123456789abcdeX", "0123456789abcdef"));
  EXPECT_FALSE(SameSecret("X123456789abcdef", "0123456789abcdef"));
  // A prefix, an extension and the empty offer are all refused.
  EXPECT_FALSE(SameSecret("0123456789abcde", "0123456789abcdef"));
  EXPECT_FALSE(SameSecret("0123456789abcdef0", "0123456789abcdef"));
  EXPECT_FALSE(SameSecret("", "0123456789abcdef"));
  // An offer that pads the secret with zero bytes is not it either.
  EXPECT_FALSE(SameSecret(std::string("0123456789abcdef\0", 17), "0123456789abcdef"));
}

TEST(TokensTest, TokensAndIncarnationsAreFreshEachTime) {
  std::set<std::string> tokens;
  std::set<uint64_t> incarnations;
  for (int i = 0; i < 100; ++i) {
    const std::string token = RandomToken();
    EXPECT_EQ(token.size(), 32u);
    tokens.insert(token);
    const uint64_t incarnation = RandomIncarnation();
    EXPECT_NE(incarnation, 0u);
    incarnations.insert(incarnation);
  }
  EXPECT_EQ(tokens.size(), 100u);
  EXPECT_EQ(incarnations.size(), 100u);
}

}  // namespace
}  // namespace hanabi
