// The actor process: fetches the run config from the learner, then N threads each step K
// games in lockstep; every step each thread hands all its games' rows to the shared
// InferenceBatcher (one forward pass for all threads), acts on its slice, and sends finished
// episodes through the EpisodeSender. A background thread pulls newer weights from the learner
// and hands them to the batcher, which swaps them in between two forward passes.
#ifndef HANABI_SAD_ACTOR_ACTOR_H_
#define HANABI_SAD_ACTOR_ACTOR_H_

#include <atomic>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "absl/time/time.h"
#include "actor/episode_sender.h"
#include "actor/inference_batcher.h"
#include "common/model/game_group.h"
#include "common/rpc/grpc_security.h"
#include "proto/learner_service.grpc.pb.h"
#include "proto/replay_service.grpc.pb.h"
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
  // Called on the batcher thread before every forward pass; empty in production. Tests throw
  // from it to inject a failing pass (InferenceBatcherOptions::before_pass).
  std::function<void()> before_pass;
  // Channels to use instead of dialing learner_address and replay_address (which then only
  // name the services in the log); null in production. Tests give in-process channels
  // (ReplayServer::InProcessChannel, grpc::Server::InProcessChannel).
  std::shared_ptr<grpc::Channel> learner_channel;
  std::shared_ptr<grpc::Channel> replay_channel;

  // INVALID_ARGUMENT naming the bad option.
  absl::Status Validate() const;
};

// The learner's run config (waiting, and saying so, while the learner is unreachable, until
// `stop`), with the options' overrides applied and validated. CANCELLED when stopped;
// FAILED_PRECONDITION when the learner refuses the actor's token.
absl::StatusOr<hanabi_sad::RunConfig> FetchRunConfig(const ActorOptions& options,
                                                     const std::atomic<bool>& stop);

// One actor process's work. Create connects and waits for what acting needs; Run acts until
// stopped or failed. The Actor owns every thread it starts and joins them on every path out of
// Run, and in its destructor.
class Actor {
 public:
  // Checks that the replay server serves the learner's game, leases an exploration slot
  // (unless options.actor_index names one) and waits for the learner's first weights, waiting
  // while either service is unreachable. CANCELLED when `stop` is set meanwhile;
  // FAILED_PRECONDITION when the replay server serves another game, the weights do not fit, a
  // service refuses the actor's token or the learner refuses a slot; INVALID_ARGUMENT for bad
  // options.
  static absl::StatusOr<std::unique_ptr<Actor>> Create(const ActorOptions& options,
                                                       const hanabi_sad::RunConfig& config,
                                                       const std::atomic<bool>& stop);
  ~Actor();  // stops and joins whatever runs
  Actor(const Actor&) = delete;
  Actor& operator=(const Actor&) = delete;

  // Acts until `stop` is set, then sends what is queued (within options.flush_deadline) and
  // returns OK; or until a thread fails: INTERNAL with the error (a forward pass or another
  // LibTorch call that threw), FAILED_PRECONDITION when the slot's lease was given to another
  // actor, the learner refuses a weights request (its token, say) rather than being away, or the
  // replay server refuses the actor's episodes (its token). Every thread is joined before it
  // returns. Call once.
  absl::Status Run(const std::atomic<bool>& stop);

 private:
  // A leased (or given) exploration slot.
  struct Slot {
    int index = 0;
    int of = 1;
    absl::Duration lease = absl::InfiniteDuration();  // infinite: given by hand
    std::string token;                                // what renewals present
  };
  // A weights pull or import that failed is tried this many times per poll, this far apart.
  static constexpr int kWeightsAttempts = 3;
  static constexpr absl::Duration kWeightsRetry = absl::Milliseconds(200);
  // What the acting threads count, read by the log line.
  struct Counters {
    std::atomic<int64_t> steps{0};  // environment steps over all games
    std::atomic<int64_t> episodes{0};
    std::atomic<int64_t> score_sum{0};
    std::atomic<int64_t> engine_ns{0};
    std::atomic<int64_t> inference_ns{0};
    std::atomic<int64_t> sending_ns{0};
  };
  // The counters at one moment, for the rates of the log line.
  struct Snapshot {
    absl::Time at;
    int64_t steps, episodes, score_sum, engine_ns, inference_ns, sending_ns;
    InferenceBatcher::Stats batch;
  };

  Actor(const ActorOptions& options, const hanabi_sad::RunConfig& config, R2d2Net net,
        torch::Device device);
  // The steps of Create.
  absl::Status Connect(const std::atomic<bool>& stop);
  // `given` when set, else a channel dialed to `address` with the actor's credentials.
  absl::StatusOr<std::shared_ptr<grpc::Channel>> ChannelTo(
      const std::string& address, std::shared_ptr<grpc::Channel> given) const;
  absl::Status LeaseSlot(const std::atomic<bool>& stop);
  absl::Status TakeFirstWeights(const std::atomic<bool>& stop);
  absl::Status CreateGames();

  void Start();
  void Shutdown();
  // Records the first failure; Run stops on it.
  void Fail(absl::Status status);
  // One acting thread: its games' steps until stopped, or failed (exceptions caught here).
  void Act(GameGroup& group);
  absl::Status ActUntilStopped(GameGroup& group);
  // The weights thread: every actor.weights_poll_s, newer weights to the batcher, and the
  // learner's newest version (for the progress line) from the same answer.
  void FollowWeights();
  // A pull of newer weights, tried again at once a few times when it fails; a warning (at most
  // every 30 s) when every try failed.
  void PullNewerWeights();
  // One pull and import. OK when settled: newer weights taken, none newer, stopping, or
  // refused for good (Run then fails); the failure, to try again, otherwise.
  absl::Status PullWeightsOnce();
  // The lease thread (a leased slot only): renewals every lease_s / 4; while the lease has
  // ended unrenewed, acting and sending pause (HoldLease); a slot lost to another actor fails
  // Run.
  void KeepLease();
  absl::Time LeaseEnds() const;
  // Acting and sending go on (held) or pause until the lease is renewed.
  void HoldLease(bool held);
  // An acting thread's wait for the lease before each step; false when stopping.
  bool WaitForLease();
  // A weights request that failed for good (a refused token, a request the learner calls bad;
  // not a learner that is away or a transient error), as FAILED_PRECONDITION.
  absl::Status RefusedWeights(const absl::Status& status) const;
  Snapshot TakeSnapshot() const;
  void LogProgress(const Snapshot& last, const Snapshot& now) const;

  const ActorOptions options_;
  const hanabi_sad::RunConfig config_;
  const std::string actor_id_;
  // Random, new in every process: with actor_id and the sequence, an episode's identity, so a
  // process started again under the same actor_id never resends its predecessor's sequences.
  const uint64_t incarnation_;
  R2d2Net net_;
  const torch::Device device_;
  std::unique_ptr<hanabi_sad::ReplayService::Stub> replay_;
  std::unique_ptr<hanabi_sad::LearnerService::Stub> learner_;
  std::shared_ptr<grpc::Channel> replay_channel_;  // the replay stub's and the sender's
  int acknowledged_log_ = -1;                      // actor.acknowledged_log's descriptor, or -1
  Slot slot_;
  int64_t first_version_ = -1;
  int64_t first_updates_ = 0;
  std::vector<std::unique_ptr<GameGroup>> groups_;
  int first_game_slot_ = 0;  // of the run's list of exploration slots

  // Made by Start.
  std::unique_ptr<InferenceBatcher> batcher_;
  std::unique_ptr<EpisodeSender> sender_;
  Counters counters_;
  std::atomic<int64_t> learner_version_{-1};  // the learner's newest, from each weights answer
  std::atomic<int64_t> fetched_version_{-1};       // the newest this actor pulled
  std::atomic<int64_t> learner_updates_{0};        // behind the newest weights (epsilon anneal)
  hanabi_sad::GetWeightsRequest weights_request_;  // the weights thread's
  // The weights thread's, after Start (learner_incarnation_ set first by TakeFirstWeights).
  uint64_t learner_incarnation_ = 0;  // the learner process whose weights the actor holds
  absl::Time last_poll_;
  int64_t last_poll_steps_ = 0;
  absl::Time next_warning_ = absl::InfinitePast();
  std::atomic<bool> acting_stop_{false};
  absl::Notification stop_background_;  // the weights and lease threads
  std::atomic<bool> failed_{false};
  absl::Mutex mu_;
  absl::Status error_ ABSL_GUARDED_BY(mu_);
  // The lease as the actor counts it (from when its granting call was sent): infinite for a
  // slot given by hand.
  mutable absl::Mutex lease_mu_;
  absl::Time lease_ends_ ABSL_GUARDED_BY(lease_mu_) = absl::InfiniteFuture();
  bool lease_held_ ABSL_GUARDED_BY(lease_mu_) = true;
  grpc::ClientContext* weights_context_ ABSL_GUARDED_BY(mu_) = nullptr;  // a pull in flight
  bool started_ = false;
  bool shut_down_ = false;
  std::vector<std::thread> workers_;
  std::thread weights_thread_;
  std::thread lease_thread_;
};

// Create, then Run; OK when stopped before acting began.
absl::Status RunActor(const ActorOptions& options, const hanabi_sad::RunConfig& config,
                      const std::atomic<bool>& stop);

}  // namespace hanabi::actor

#endif  // HANABI_SAD_ACTOR_ACTOR_H_
