// Checks an incoming episode against the run config's game before anything of it is stored.
#ifndef HANABI_SAD_COMMON_WIRE_EPISODE_VALIDATOR_H_
#define HANABI_SAD_COMMON_WIRE_EPISODE_VALIDATOR_H_

#include <cstddef>
#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "common/wire/run_config.h"
#include "proto/episode.pb.h"

namespace hanabi {

// The longest actor_id an episode may carry (the learner's RegisterActor and GetWeights take
// the same): an id is stored with every episode and in the replay's index.
inline constexpr size_t kMaxActorIdBytes = 256;

// The largest priority the replay takes, at insert (an episode's initial_priority) and in
// priority updates. The reference's priorities are 0.9 max + 0.1 mean |TD| of returns bounded
// by the game's score (25 for Hanabi-Full), so a priority near this is a broken or hostile
// client, and one would take over the sampling.
inline constexpr double kMaxPriority = 1e4;

// The most bytes a valid episode of `shape` takes on the wire: every tensor at the longest
// episode, the longest actor_id, and room for the shapes, tags and scalars. An episode over
// it is refused before anything else is checked.
int64_t MaxEpisodeBytes(const GameShape& shape);

// OK, or INVALID_ARGUMENT whose message names the field and what was expected. `reason` (if
// not null) receives a short stable name of the failed check for the rejection counters
// ("episode_bytes", "unknown_fields", "actor_id", "num_players", "num_steps",
// "observations", ...). Fields this build does not know (from a newer or a broken client) are
// refused too: they would be stored, logged and sampled without anyone reading them.
absl::Status ValidateEpisode(const hanabi_sad::Episode& episode, const GameShape& shape,
                             std::string* reason);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_WIRE_EPISODE_VALIDATOR_H_
