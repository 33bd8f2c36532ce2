// One simulated actor for actor_swarm: every call a real actor process makes (actor/actor.h),
// on the real actor's schedule, without its games or its network: the run config from the
// learner and the replay server's (once), a lease on an exploration slot renewed every
// lease_s / 4, a weights poll every actor.weights_poll_s (taking what the learner sends), the
// replay's stats every actor.log_interval_s, and one insert stream (the actor's EpisodeSender)
// of recorded episodes at a given rate. tests/in_process/actor_test.cc checks its calls against
// a real actor's. One thread (the sender has its own two).
#ifndef HANABI_SAD_TESTS_SIMULATED_ACTOR_H_
#define HANABI_SAD_TESTS_SIMULATED_ACTOR_H_

#include <atomic>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "actor/episode_sender.h"
#include "grpcpp/grpcpp.h"
#include "proto/learner_service.grpc.pb.h"
#include "proto/replay_service.grpc.pb.h"

namespace hanabi::test_support {

struct SimulatedActorCounters {
  // Failed calls by kind.
  std::atomic<int64_t> lease_errors{0};
  std::atomic<int64_t> weights_errors{0};
  std::atomic<int64_t> send_errors{0};
  std::atomic<int64_t> config_errors{0};  // the learner's or the replay's GetConfig, GetStats
  std::atomic<int64_t> lease_calls{0};
  std::atomic<int64_t> weights_pulls{0};
  std::atomic<int64_t> weights_bytes{0};
};

struct SimulatedActorOptions {
  int id = 0;  // its actor_id is "swarm-ID"
  const hanabi_sad::RunConfig* config = nullptr;
  // Connections of its own, as an actor process has.
  std::shared_ptr<grpc::Channel> learner;
  std::shared_ptr<grpc::Channel> replay;
  std::string replay_address;  // for the sender's log
  const std::vector<hanabi_sad::Episode>* episodes = nullptr;
  double episodes_per_s = 1;
  SimulatedActorCounters* counters = nullptr;
};

class SimulatedActor {
 public:
  explicit SimulatedActor(const SimulatedActorOptions& options);
  ~SimulatedActor();  // joins

  // Acts (on its own thread) until `stop` is set.
  void Start(const std::atomic<bool>& stop);
  // Joins its thread and stops its sender (what is still queued need not arrive).
  void Join();
  int64_t acknowledged() const { return sender_->stats().acknowledged; }
  bool leased() const { return leased_.load(); }
  const actor::EpisodeSender::Stats& final_stats() const { return stats_; }
  const std::vector<double>& latencies() const { return latencies_; }

 private:
  std::string name() const;
  // A new lease, or the renewal of the one held; false (counted) when refused.
  bool Lease();
  void PollWeights();
  void ReplayStats();
  void Run(const std::atomic<bool>& stop);

  const SimulatedActorOptions options_;
  const absl::Duration period_;
  const uint64_t incarnation_;
  std::unique_ptr<hanabi_sad::LearnerService::Stub> learner_;
  std::unique_ptr<hanabi_sad::ReplayService::Stub> replay_;
  std::unique_ptr<actor::EpisodeSender> sender_;
  std::thread thread_;
  std::atomic<bool> leased_{false};
  int slot_ = -1;
  std::string token_;
  int64_t version_ = -1;
  uint64_t learner_incarnation_ = 0;
  actor::EpisodeSender::Stats stats_;
  std::vector<double> latencies_;
};

}  // namespace hanabi::test_support

#endif  // HANABI_SAD_TESTS_SIMULATED_ACTOR_H_
