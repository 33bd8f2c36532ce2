#include "common/base/status_macros.h"

#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gtest/gtest.h"

namespace hanabi {
namespace {

absl::Status Check(bool ok, int* calls) {
  ++*calls;
  return ok ? absl::OkStatus() : absl::InvalidArgumentError("not ok");
}

absl::Status TwoChecks(bool first, bool second, int* calls) {
  RETURN_IF_ERROR(Check(first, calls));
  RETURN_IF_ERROR(Check(second, calls));
  return absl::OkStatus();
}

TEST(StatusMacrosTest, ReturnIfErrorStopsAtTheFirstError) {
  int calls = 0;
  EXPECT_TRUE(TwoChecks(true, true, &calls).ok());
  EXPECT_EQ(calls, 2);
  calls = 0;
  const absl::Status status = TwoChecks(false, true, &calls);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(status.message(), "not ok");
  EXPECT_EQ(calls, 1);
}

absl::StatusOr<std::unique_ptr<std::string>> MakeText(bool ok) {
  if (!ok) return absl::NotFoundError("no text");
  return std::make_unique<std::string>("text");
}

// Two ASSIGN_OR_RETURN on one function (distinct hidden names), one into a declaration and one
// into an existing variable, with a move-only value.
absl::StatusOr<std::string> Joined(bool first, bool second) {
  ASSIGN_OR_RETURN(auto a, MakeText(first));
  std::unique_ptr<std::string> b;
  ASSIGN_OR_RETURN(b, MakeText(second));
  return *a + "+" + *b;
}

TEST(StatusMacrosTest, AssignOrReturnMovesTheValueOrReturnsTheStatus) {
  auto both = Joined(true, true);
  ASSERT_TRUE(both.ok());
  EXPECT_EQ(*both, "text+text");
  auto failed = Joined(true, false);
  EXPECT_EQ(failed.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(failed.status().message(), "no text");
}

}  // namespace
}  // namespace hanabi
