#include "common/wire/episode_digest.h"

#include "absl/strings/str_cat.h"

namespace hanabi {

uint64_t EpisodeDigest(const hanabi_sad::Episode& episode) {
  const std::string bytes = episode.SerializeAsString();
  uint64_t hash = 0xcbf29ce484222325ull;
  for (const char c : bytes) {
    hash ^= static_cast<unsigned char>(c);
    hash *= 0x100000001b3ull;
  }
  return hash;
}

std::string EpisodeDigestHex(const hanabi_sad::Episode& episode) {
  return absl::StrCat(absl::Hex(EpisodeDigest(episode), absl::kZeroPad16));
}

}  // namespace hanabi
