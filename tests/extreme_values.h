// Extreme values of every numeric field of a config message, as `field.path=value` overrides
// (the form of --set): the type's least and greatest, around zero, and for floating-point
// fields the infinities, NaN, the tiniest and the largest magnitudes. The tests that prove
// "every value the validator accepts runs or is refused with a clear error" walk these.
#ifndef HANABI_SAD_TESTS_EXTREME_VALUES_H_
#define HANABI_SAD_TESTS_EXTREME_VALUES_H_

#include <string>
#include <vector>

#include "google/protobuf/descriptor.h"

namespace hanabi::test_support {

struct ExtremeValue {
  std::string field;     // "learner.learning_rate"
  std::string override;  // "learner.learning_rate=1e+38"
};

// Every numeric field under `message`, recursively, each path prefixed by `prefix` (with a dot
// when not empty).
std::vector<ExtremeValue> ExtremeValues(const google::protobuf::Descriptor& message,
                                        const std::string& prefix = "");

}  // namespace hanabi::test_support

#endif  // HANABI_SAD_TESTS_EXTREME_VALUES_H_
