#include "common/rpc/host_port.h"

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace hanabi {
namespace {

using ::testing::HasSubstr;

TEST(HostPortTest, SplitsHostAndPort) {
  auto v4 = ParseHostPort("127.0.0.1:7100");
  ASSERT_TRUE(v4.ok()) << v4.status();
  EXPECT_EQ(v4->host, "127.0.0.1");
  EXPECT_EQ(v4->port, 7100);
  auto name = ParseHostPort("learner:0");
  ASSERT_TRUE(name.ok()) << name.status();
  EXPECT_EQ(name->host, "learner");
  EXPECT_EQ(name->port, 0);
  auto v6 = ParseHostPort("[::1]:65535");
  ASSERT_TRUE(v6.ok()) << v6.status();
  EXPECT_EQ(v6->host, "::1");
  EXPECT_EQ(v6->port, 65535);
}

TEST(HostPortTest, RefusesWhatIsNotHostColonPort) {
  for (const char* address :
       {"", "127.0.0.1", ":7100", "host:", "host:65536", "host:-1", "host:+80", "host:7100x",
        "host:123456", "::1:7100", "[::1:7100", "[]:7100"}) {
    auto parsed = ParseHostPort(address);
    ASSERT_FALSE(parsed.ok()) << address;
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument) << address;
    EXPECT_THAT(parsed.status().message(), HasSubstr("is not host:port")) << address;
    EXPECT_THAT(parsed.status().message(), HasSubstr(absl::StrCat("\"", address, "\"")));
  }
}

TEST(HostPortTest, UrlHostBracketsIpv6) {
  EXPECT_EQ(UrlHost("127.0.0.1"), "127.0.0.1");
  EXPECT_EQ(UrlHost("learner"), "learner");
  EXPECT_EQ(UrlHost("::1"), "[::1]");
}

}  // namespace
}  // namespace hanabi
