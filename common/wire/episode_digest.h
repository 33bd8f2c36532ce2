// A digest of an episode's whole content, for audits: the actor writes it beside each
// acknowledged episode (actor.acknowledged_log) and `replay_server --list_episodes` beside each
// stored one, so a test can check that what the replay holds is what was sent, not only that
// an episode of that identity is there.
#ifndef HANABI_SAD_COMMON_WIRE_EPISODE_DIGEST_H_
#define HANABI_SAD_COMMON_WIRE_EPISODE_DIGEST_H_

#include <cstdint>
#include <string>

#include "proto/episode.pb.h"

namespace hanabi {

// FNV-1a (64 bits) of the episode's serialized bytes. Stable across processes and machines of
// one build: protobuf writes known fields in field-number order, and an episode has no maps.
// Not a cryptographic hash: it finds damage and mix-ups, not forgeries.
uint64_t EpisodeDigest(const hanabi_sad::Episode& episode);

// The digest as 16 hexadecimal digits.
std::string EpisodeDigestHex(const hanabi_sad::Episode& episode);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_WIRE_EPISODE_DIGEST_H_
