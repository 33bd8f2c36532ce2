// The one wait-for-a-condition of the tests and benches: a condition polled until it holds or
// a deadline passes (GoogleTest-free, as all of hanabi_test_support).
#ifndef HANABI_SAD_TESTS_POLL_UNTIL_H_
#define HANABI_SAD_TESTS_POLL_UNTIL_H_

#include <functional>

#include "absl/time/time.h"

namespace hanabi::test_support {

// Calls `done` at once, then every `interval`, until it returns true (then true) or `timeout`
// has passed since the call (then false, after one last call at the deadline).
bool PollUntil(absl::Duration timeout, const std::function<bool()>& done,
               absl::Duration interval = absl::Milliseconds(20));

}  // namespace hanabi::test_support

#endif  // HANABI_SAD_TESTS_POLL_UNTIL_H_
