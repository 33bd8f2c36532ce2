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
#include "common/grpc_security.h"
#include "proto/run_config.pb.h"

namespace hanabi::actor {

struct ActorOptions {
  std::string learner_address;  // host:port
  std::string replay_address;   // host:port
  // Overrides of the run config's actor section; unset: the learner's config.
  int threads = -1;
  int games_per_thread = -1;
  std::string device;
  // This process's place in the whole run's list of exploration slots (the Ape-X schedule):
  // actor_index of num_actors. actor_index -1: a slot leased from the learner
  // (LearnerService.RegisterActor, of the config's actor.num_actors), renewed while acting;
  // num_actors is then unused.
  int actor_index = -1;
  int num_actors = 1;
  // TLS and the actor's token for both services.
  Security security;
  std::string actor_id;  // empty: host:pid
  // How long shutdown may spend sending queued episodes.
  absl::Duration flush_deadline = absl::Seconds(10);

  // INVALID_ARGUMENT naming the bad option.
  absl::Status Validate() const;
};

// The learner's run config (waiting, and saying so, while the learner is unreachable, until
// `stop`), with the options' overrides applied and validated. CANCELLED when stopped;
// FAILED_PRECONDITION when the learner refuses the actor's token.
absl::StatusOr<hanabi_sad::RunConfig> FetchRunConfig(const ActorOptions& options,
                                                     const std::atomic<bool>& stop);

// Acts until `stop` is set, then sends what is queued (within options.flush_deadline) and
// returns OK. FAILED_PRECONDITION when the replay server serves another game than the learner,
// the learner's weights do not fit, a service refuses the actor's token, or its leased slot was
// given to another actor (its lease expired); INVALID_ARGUMENT for bad options.
absl::Status RunActor(const ActorOptions& options, const hanabi_sad::RunConfig& config,
                      const std::atomic<bool>& stop);

}  // namespace hanabi::actor

#endif  // HANABI_SAD_ACTOR_ACTOR_H_
