// Checks an incoming episode against the run config's game before anything of it is stored.
#ifndef HANABI_SAD_COMMON_WIRE_EPISODE_VALIDATOR_H_
#define HANABI_SAD_COMMON_WIRE_EPISODE_VALIDATOR_H_

#include <string>

#include "absl/status/status.h"
#include "common/wire/run_config.h"
#include "proto/episode.pb.h"

namespace hanabi {

// OK, or INVALID_ARGUMENT whose message names the field and what was expected. `reason` (if
// not null) receives a short stable name of the failed check for the rejection counters
// ("num_players", "num_steps", "observations", ...).
absl::Status ValidateEpisode(const hanabi_sad::Episode& episode, const GameShape& shape,
                             std::string* reason);

}  // namespace hanabi

#endif  // HANABI_SAD_COMMON_WIRE_EPISODE_VALIDATOR_H_
