// Episodes played for tests and benchmarks, in the wire form the actor records
// (common/wire/episode_recorder.h). GoogleTest-free, so that benchmarks link them too.
#ifndef HANABI_SAD_TESTS_EPISODE_FIXTURES_H_
#define HANABI_SAD_TESTS_EPISODE_FIXTURES_H_

#include <cstdint>
#include <random>
#include <string>

#include "common/hanabi/environment.h"
#include "common/hanabi/hanabi_env.h"
#include "proto/episode.pb.h"

namespace hanabi::test_support {

// Plays one episode with uniformly random legal actions (greedy = executed) and returns it:
// a realistic episode for tests and benchmarks.
hanabi_sad::Episode RecordRandomEpisode(Environment* env, std::mt19937_64* rng,
                                        const std::string& actor_id, uint64_t sequence);

// Plays one Hanabi episode that runs about as long as a trained agent's (about 60 moves for 2
// players): play a card that is playable (it looks at the true card, which no player could),
// else mostly hint, else discard. For benchmarks that need realistic episode lengths.
hanabi_sad::Episode RecordLongEpisode(HanabiEnv* env, std::mt19937_64* rng,
                                      const std::string& actor_id, uint64_t sequence);

}  // namespace hanabi::test_support

#endif  // HANABI_SAD_TESTS_EPISODE_FIXTURES_H_
