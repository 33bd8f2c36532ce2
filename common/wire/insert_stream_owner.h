// What an InsertEpisodes call says of its actor process (proto/replay_service.proto): the
// metadata key and its value, ACTOR_ID#INCARNATION (hex). The replay server keeps one insert
// stream per owner: a newer stream of the same owner ends the older one at once, which a
// reconnected actor left half-open or dead (replay_server/insert_streams.h).
#ifndef HANABI_SAD_COMMON_WIRE_INSERT_STREAM_OWNER_H_
#define HANABI_SAD_COMMON_WIRE_INSERT_STREAM_OWNER_H_

#include <cstdint>
#include <string>

#include "absl/strings/str_cat.h"

namespace hanabi {

inline constexpr char kInsertStreamOwnerMetadata[] = "hanabi-insert-stream-owner";

inline std::string InsertStreamOwner(const std::string& actor_id, uint64_t incarnation) {
  return absl::StrCat(actor_id, "#", absl::Hex(incarnation));
}

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_WIRE_INSERT_STREAM_OWNER_H_
