// The actor process: fetches the run config from the learner, then N threads each step K
// games in lockstep; every step each thread hands all its games' rows to the shared
// InferenceBatcher (one forward pass for all threads), acts on its slice, and sends finished
// episodes through the EpisodeSender. A background thread pulls newer weights from the learner
// and hands them to the batcher, which swaps them in between two forward passes.
#ifndef HANABI_SAD_ACTOR_ACTOR_H_
#define HANABI_SAD_ACTOR_ACTOR_H_

#include <atomic>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "proto/run_config.pb.h"

namespace hanabi::actor {

struct ActorOptions {
  std::string learner_address;  // host:port
  std::string replay_address;   // host:port
  // Overrides of the run config's actor section; unset: the learner's config.
  int threads = -1;
  int games_per_thread = -1;
  std::string device;
  // This process's place in the whole run's list of exploration slots: actor_index of
  // num_actors. actor_index -1: a random place (containers scaled with compose cannot know
  // theirs; in expectation the rates are the same).
  int actor_index = 0;
  int num_actors = 1;
  std::string actor_id;  // empty: host:pid
  // How long shutdown may spend sending queued episodes.
  absl::Duration flush_deadline = absl::Seconds(10);

  // INVALID_ARGUMENT naming the bad option.
  absl::Status Validate() const;
};

// The learner's run config (waiting, and saying so, while the learner is unreachable, until
// `stop`), with the options' overrides applied and validated. CANCELLED when stopped.
absl::StatusOr<hanabi_sad::RunConfig> FetchRunConfig(const ActorOptions& options,
                                                     const std::atomic<bool>& stop);

// Acts until `stop` is set, then sends what is queued (within options.flush_deadline) and
// returns OK. FAILED_PRECONDITION when the replay server serves another game than the learner
// or the learner's weights do not fit; INVALID_ARGUMENT for bad options.
absl::Status RunActor(const ActorOptions& options, const hanabi_sad::RunConfig& config,
                      const std::atomic<bool>& stop);

}  // namespace hanabi::actor

#endif  // HANABI_SAD_ACTOR_ACTOR_H_
