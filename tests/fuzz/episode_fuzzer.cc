// Fuzzes what the replay server and the learner do with an episode off the wire (an Episode
// message's bytes). For each game of FuzzGames the validator rules; an episode it accepts must
// then come back unchanged from the replay's compact form, also through the checkpoint's bytes
// of that form, and the learner must make it into a training batch: the replay stores nothing
// the learner cannot use.
#include <cstdint>

#include "common/wire/episode_validator.h"
#include "google/protobuf/util/message_differencer.h"
#include "learner/training_batch.h"
#include "replay_server/storage/stored_episode.h"
#include "tests/fuzz/fuzz_support.h"

namespace hanabi::fuzz {
namespace {

void CheckSame(const hanabi_sad::Episode& a, const hanabi_sad::Episode& b,
               const std::string& what) {
  Check(google::protobuf::util::MessageDifferencer::Equals(a, b), what);
}

void Run(const uint8_t* data, size_t size) {
  hanabi_sad::Episode episode;
  if (!episode.ParseFromArray(data, static_cast<int>(size))) return;
  for (const FuzzGame& game : FuzzGames()) {
    std::string reason;
    if (!ValidateEpisode(episode, game.shape, &reason).ok()) continue;

    auto stored = replay::StoredEpisode::Compact(episode);
    hanabi_sad::Episode expanded;
    stored->Expand(&expanded);
    CheckSame(expanded, episode, game.name + ": the compact form expands to another episode");
    auto parsed = replay::StoredEpisode::Parse(stored->Serialize());
    CheckOk(parsed.status(), game.name + ": the compact form's bytes do not parse back");
    hanabi_sad::Episode reparsed;
    (*parsed)->Expand(&reparsed);
    CheckSame(reparsed, episode, game.name + ": the compact form's bytes give another episode");

    const hanabi_sad::Episode* episodes[] = {&episode};
    const uint64_t keys[] = {1};
    const double probabilities[] = {1.0};
    auto batch = learner::MakeTrainingBatch(*game.env, game.shape, episodes, keys, probabilities,
                                            /*replay_size=*/1, /*beta=*/0.4);
    CheckOk(batch.status(), game.name + ": the learner refuses an episode the replay accepted");
  }
}

}  // namespace
}  // namespace hanabi::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  hanabi::fuzz::Run(data, size);
  return 0;
}
