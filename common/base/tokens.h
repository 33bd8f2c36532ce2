// Random identifiers a process makes for itself: incarnations (a learner's, an actor's: new in
// every process, so what a restarted process sends is never taken for its predecessor's) and
// secret tokens (a slot lease's), from std::random_device, the kernel's random source; and the
// comparison of secrets in constant time.
#ifndef HANABI_SAD_COMMON_BASE_TOKENS_H_
#define HANABI_SAD_COMMON_BASE_TOKENS_H_

#include <cstddef>
#include <cstdint>
#include <random>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace hanabi {

// A random 64-bit id, never 0 (0 means "none" on the wire).
inline uint64_t RandomIncarnation() {
  std::random_device random;
  uint64_t id = 0;
  while (id == 0) id = (static_cast<uint64_t>(random()) << 32) ^ random();
  return id;
}

// 128 random bits in hexadecimal: a token nobody else can guess.
inline std::string RandomToken() {
  std::random_device random;
  std::string token;
  for (int i = 0; i < 4; ++i) {
    absl::StrAppend(&token, absl::Hex(static_cast<uint32_t>(random()), absl::kZeroPad8));
  }
  return token;
}

// Whether `offered` equals `secret`, in time that depends only on the secret's length: every
// byte of the secret is compared whatever the offer (a shorter or longer one included), so a
// caller cannot find a token byte by byte, or its length, from how fast it is refused.
inline bool SameSecret(absl::string_view offered, absl::string_view secret) {
  unsigned char diff = offered.size() == secret.size() ? 0 : 1;
  for (size_t i = 0; i < secret.size(); ++i) {
    const unsigned char o = i < offered.size() ? static_cast<unsigned char>(offered[i]) : 0;
    diff |= o ^ static_cast<unsigned char>(secret[i]);
  }
  return diff == 0;
}

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_BASE_TOKENS_H_
