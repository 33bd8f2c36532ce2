#include "tests/poll_until.h"

#include <algorithm>

#include "absl/time/clock.h"

namespace hanabi::test_support {

bool PollUntil(absl::Duration timeout, const std::function<bool()>& done, absl::Duration interval) {
  const absl::Time deadline = absl::Now() + timeout;
  while (!done()) {
    const absl::Time now = absl::Now();
    if (now >= deadline) return false;
    absl::SleepFor(std::min(interval, deadline - now));
  }
  return true;
}

}  // namespace hanabi::test_support
